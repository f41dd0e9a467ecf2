set(semvis_sfm_deps semvis::core semvis::lie)
if(TARGET semvis_camera)
  list(APPEND semvis_sfm_deps semvis::camera)
endif()

semvis_add_library(NAME sfm
  SRCS measurement_matrix.cc factorization.cc metric_upgrade.cc
  DEPS ${semvis_sfm_deps} Eigen3::Eigen)

semvis_add_test(MODULE sfm NAME measurement_matrix SRCS measurement_matrix_test.cc DEPS semvis::sfm)
semvis_add_test(MODULE sfm NAME factorization SRCS factorization_test.cc DEPS semvis::sfm)
semvis_add_test(MODULE sfm NAME metric_upgrade SRCS metric_upgrade_test.cc DEPS semvis::sfm)

semvis_add_benchmark(NAME factorization SRCS factorization_bench.cc DEPS semvis::sfm)
