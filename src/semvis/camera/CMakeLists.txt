semvis_add_library(NAME camera
  SRCS camera.cc sem_optics.cc camera_io.cc
  DEPS semvis::lie semvis::core Eigen3::Eigen nlohmann_json::nlohmann_json)
