set(semvis_sfm_deps semvis::core semvis::lie semvis::features)
if(TARGET semvis_camera)
  list(APPEND semvis_sfm_deps semvis::camera)
endif()

# CGAL (surface_mesh.cc only) compiles as its own object library, so that its -frounding-math
# stays off the rest of sfm and no CGAL target enters the exported link interface.
add_library(semvis_sfm_cgal OBJECT surface_mesh.cc)
target_compile_options(semvis_sfm_cgal PRIVATE ${SEMVIS_WARNINGS})
target_compile_definitions(semvis_sfm_cgal PRIVATE CGAL_EIGEN3_ENABLED)
target_include_directories(semvis_sfm_cgal PRIVATE ${PROJECT_SOURCE_DIR}/src)
target_link_libraries(semvis_sfm_cgal PRIVATE CGAL::CGAL semvis::core semvis::lie semvis::mesh
  Eigen3::Eigen)

# CGAL's exact number types, linked by name: CGAL's own variables hold absolute paths, which
# would tie the installed package to this machine.
set(semvis_sfm_number_libs "")
foreach(lib IN LISTS GMPXX_LIBRARIES MPFR_LIBRARIES GMP_LIBRARIES)
  get_filename_component(name "${lib}" NAME_WE)
  string(REGEX REPLACE "^lib" "" name "${name}")
  list(APPEND semvis_sfm_number_libs ${name})
endforeach()

semvis_add_library(NAME sfm
  SRCS measurement_matrix.cc factorization.cc metric_upgrade.cc
       track_completion.cc observation_refinement.cc reconstruction.cc pipeline.cc depth_order.cc
       export.cc report.cc
       bundle_adjustment.cc $<TARGET_OBJECTS:semvis_sfm_cgal>
  DEPS ${semvis_sfm_deps} semvis::mesh semvis::render Eigen3::Eigen
  PRIVATE_DEPS semvis::image_io ${OpenCV_LIBS} nlohmann_json::nlohmann_json Ceres::ceres
               ${semvis_sfm_number_libs})
target_include_directories(semvis_sfm SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})

semvis_add_test(MODULE sfm NAME measurement_matrix SRCS measurement_matrix_test.cc DEPS semvis::sfm)
semvis_add_test(MODULE sfm NAME factorization SRCS factorization_test.cc DEPS semvis::sfm)
semvis_add_test(MODULE sfm NAME metric_upgrade SRCS metric_upgrade_test.cc DEPS semvis::sfm)
semvis_add_test(MODULE sfm NAME track_completion SRCS track_completion_test.cc DEPS semvis::sfm)
semvis_add_test(MODULE sfm NAME observation_refinement SRCS observation_refinement_test.cc DEPS semvis::sfm)
semvis_add_test(MODULE sfm NAME bundle_adjustment SRCS bundle_adjustment_test.cc DEPS semvis::sfm)
semvis_add_test(MODULE sfm NAME surface_mesh SRCS surface_mesh_test.cc DEPS semvis::sfm)
semvis_add_test(MODULE sfm NAME report SRCS report_test.cc DEPS semvis::sfm nlohmann_json::nlohmann_json)
semvis_add_test(MODULE sfm NAME depth_order SRCS depth_order_test.cc DEPS semvis::sfm)
semvis_add_test(MODULE sfm NAME export SRCS export_test.cc DEPS semvis::sfm nlohmann_json::nlohmann_json)
if(TARGET semvis_microscope)
  semvis_add_test(MODULE sfm NAME pipeline SRCS pipeline_test.cc
    DEPS semvis::sfm semvis::microscope nlohmann_json::nlohmann_json)
  semvis_add_test(MODULE sfm NAME reproducible SRCS reproducible_test.cc
    DEPS semvis::sfm semvis::microscope)
endif()

semvis_add_benchmark(NAME factorization SRCS factorization_bench.cc DEPS semvis::sfm)
semvis_add_benchmark(NAME bundle_adjustment SRCS bundle_adjustment_bench.cc DEPS semvis::sfm)
semvis_add_benchmark(NAME surface_mesh SRCS surface_mesh_bench.cc DEPS semvis::sfm)
