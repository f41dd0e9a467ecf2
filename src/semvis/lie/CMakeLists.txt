semvis_add_library(NAME lie
  SRCS so3.cc se3.cc se2.cc
  DEPS semvis::core Eigen3::Eigen)
