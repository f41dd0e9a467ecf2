# The core proper needs Eigen only, so that a consumer of semvis::lie or semvis::camera alone
# needs no OpenCV (issue 16, item 5). Image files (image_io.h) are their own target.
semvis_add_library(NAME core
  SRCS check.cc log.cc file.cc paths.cc stats.cc
  DEPS Eigen3::Eigen)

semvis_add_library(NAME image_io
  SRCS image_io.cc image_codecs.cc
  DEPS semvis::core
  PRIVATE_DEPS ${OpenCV_LIBS} PNG::PNG JPEG::JPEG)
target_include_directories(semvis_image_io SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})

semvis_add_test(MODULE core NAME core SRCS check_test.cc file_test.cc paths_test.cc image_test.cc
  DEPS semvis::image_io)
semvis_add_test(MODULE core NAME image_codecs SRCS image_codecs_test.cc
  DEPS semvis::image_io ${OpenCV_LIBS})
if(TARGET test_core_image_codecs)
  target_include_directories(test_core_image_codecs SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
endif()
