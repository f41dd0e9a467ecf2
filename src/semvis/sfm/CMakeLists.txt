find_package(Ceres 2.1 REQUIRED)  # bundle_adjustment.cc
set(semvis_sfm_deps semvis::core semvis::lie)
if(TARGET semvis_camera)
  list(APPEND semvis_sfm_deps semvis::camera)
endif()

semvis_add_library(NAME sfm
  SRCS measurement_matrix.cc factorization.cc metric_upgrade.cc
       features.cc matching.cc tracks.cc reconstruction.cc export.cc
       bundle_adjustment.cc
  DEPS ${semvis_sfm_deps} Eigen3::Eigen
  PRIVATE_DEPS ${OpenCV_LIBS} nlohmann_json::nlohmann_json Ceres::ceres)
target_include_directories(semvis_sfm SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})

semvis_add_test(MODULE sfm NAME measurement_matrix SRCS measurement_matrix_test.cc DEPS semvis::sfm)
semvis_add_test(MODULE sfm NAME factorization SRCS factorization_test.cc DEPS semvis::sfm)
semvis_add_test(MODULE sfm NAME metric_upgrade SRCS metric_upgrade_test.cc DEPS semvis::sfm)
semvis_add_test(MODULE sfm NAME matching SRCS matching_test.cc DEPS semvis::sfm)
semvis_add_test(MODULE sfm NAME tracks SRCS tracks_test.cc DEPS semvis::sfm)
semvis_add_test(MODULE sfm NAME bundle_adjustment SRCS bundle_adjustment_test.cc DEPS semvis::sfm)
semvis_add_test(MODULE sfm NAME export SRCS export_test.cc DEPS semvis::sfm nlohmann_json::nlohmann_json)
if(TARGET semvis_microscope)
  semvis_add_test(MODULE sfm NAME reconstruction SRCS reconstruction_test.cc
    DEPS semvis::sfm semvis::microscope nlohmann_json::nlohmann_json)
endif()

semvis_add_benchmark(NAME factorization SRCS factorization_bench.cc DEPS semvis::sfm)
semvis_add_benchmark(NAME bundle_adjustment SRCS bundle_adjustment_bench.cc DEPS semvis::sfm)
