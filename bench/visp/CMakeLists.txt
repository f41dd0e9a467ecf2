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
