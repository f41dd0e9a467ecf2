semvis_add_library(NAME lie
  SRCS so3.cc se3.cc se2.cc
  DEPS semvis::core Eigen3::Eigen)

semvis_add_test(MODULE lie NAME lie SRCS lie_test.cc DEPS semvis::lie)
semvis_add_benchmark(NAME lie SRCS lie_bench.cc DEPS semvis::lie)
