semvis_add_library(NAME core
  SRCS check.cc log.cc file.cc image_io.cc stats.cc
  DEPS Eigen3::Eigen
  PRIVATE_DEPS ${OpenCV_LIBS})
target_include_directories(semvis_core SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})

semvis_add_test(MODULE core NAME core SRCS check_test.cc file_test.cc image_test.cc DEPS semvis::core)
