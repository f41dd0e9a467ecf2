# The feature front end of structure from motion (thesis sec. 5.1.1): detection, pairwise
# matching with the two-view filter, tracks. Core only; OpenCV stays private.
semvis_add_library(NAME features
  SRCS features.cc matching.cc tracks.cc
  DEPS semvis::core Eigen3::Eigen
  PRIVATE_DEPS ${OpenCV_LIBS})
target_include_directories(semvis_features SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})

semvis_add_test(MODULE features NAME features SRCS features_test.cc DEPS semvis::features)
semvis_add_test(MODULE features NAME matching SRCS matching_test.cc DEPS semvis::features)
semvis_add_test(MODULE features NAME tracks SRCS tracks_test.cc DEPS semvis::features)

if(TARGET semvis_microscope)
  semvis_add_benchmark(NAME features SRCS features_bench.cc
    DEPS semvis::features semvis::microscope)
endif()
