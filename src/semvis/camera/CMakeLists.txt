semvis_add_library(NAME camera
  SRCS camera.cc sem_optics.cc camera_io.cc
  DEPS semvis::lie semvis::core Eigen3::Eigen nlohmann_json::nlohmann_json)

semvis_add_test(MODULE camera NAME camera SRCS camera_test.cc DEPS semvis::camera)
semvis_add_benchmark(NAME camera SRCS camera_bench.cc DEPS semvis::camera)
