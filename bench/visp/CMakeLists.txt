# Optional side-by-side benchmark against ViSP's model-based edge tracker (issue 4). Built
# only when SEMVIS_WITH_VISP is on and find_package(VISP) succeeds (Debian: libvisp-dev).
#
# ViSP 3.5's headers do not compile as C++20 (template-id constructors), so they live in one
# C++17 object library behind visp_edge_tracker.h; the rest is C++20 like semvis.
add_library(semvis_visp_edge_tracker OBJECT visp_edge_tracker.cc)
set_target_properties(semvis_visp_edge_tracker PROPERTIES CXX_STANDARD 17)
target_compile_options(semvis_visp_edge_tracker PRIVATE ${SEMVIS_WARNINGS})
# Third-party headers never see -Werror.
target_include_directories(semvis_visp_edge_tracker SYSTEM PRIVATE ${VISP_INCLUDE_DIRS})
target_link_libraries(semvis_visp_edge_tracker PRIVATE Eigen3::Eigen)

add_executable(bench_visp_compare visp_compare.cc cao_model.cc $<TARGET_OBJECTS:semvis_visp_edge_tracker>)
target_compile_options(bench_visp_compare PRIVATE ${SEMVIS_WARNINGS})
target_include_directories(bench_visp_compare PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_definitions(bench_visp_compare PRIVATE SEMVIS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_link_libraries(bench_visp_compare PRIVATE semvis::microscope semvis::track
  nlohmann_json::nlohmann_json CLI11::CLI11 ${VISP_LIBRARIES})

# The mesh -> .cao converter needs no ViSP to test.
semvis_add_test(MODULE visp NAME cao_model SRCS cao_model_test.cc cao_model.cc DEPS semvis::mesh)
if(TARGET test_visp_cao_model)
  target_include_directories(test_visp_cao_model PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
endif()

# ViSP on image files (real video), ViSP only, for the whole-process timing against
# `semvis track` (scripts/visp_castel.sh).
add_executable(visp_track_images visp_track_images.cc)
set_target_properties(visp_track_images PROPERTIES CXX_STANDARD 17)
target_compile_options(visp_track_images PRIVATE ${SEMVIS_WARNINGS})
target_include_directories(visp_track_images SYSTEM PRIVATE ${VISP_INCLUDE_DIRS})
target_link_libraries(visp_track_images PRIVATE ${VISP_LIBRARIES})

# The semvis side of the real-video comparison: pose agreement, overlays, per-edge diagnosis.
add_executable(bench_visp_castel visp_castel.cc)
target_compile_options(bench_visp_castel PRIVATE ${SEMVIS_WARNINGS})
target_link_libraries(bench_visp_castel PRIVATE semvis::microscope semvis::track
  nlohmann_json::nlohmann_json CLI11::CLI11)

# Reference poses for the castle video from its depth images (ViSP's dense depth tracker).
add_executable(visp_rgbd_reference visp_rgbd_reference.cc)
set_target_properties(visp_rgbd_reference PROPERTIES CXX_STANDARD 17)
target_compile_options(visp_rgbd_reference PRIVATE ${SEMVIS_WARNINGS})
target_include_directories(visp_rgbd_reference SYSTEM PRIVATE ${VISP_INCLUDE_DIRS})
target_link_libraries(visp_rgbd_reference PRIVATE ${VISP_LIBRARIES})
