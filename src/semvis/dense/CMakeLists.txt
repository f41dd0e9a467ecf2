find_package(Threads REQUIRED)
semvis_add_library(NAME dense
  SRCS rectification.cc pair_selection.cc disparity.cc fusion.cc dense.cc dense_io.cc dense_report.cc
  DEPS semvis::core semvis::sfm Eigen3::Eigen
  PRIVATE_DEPS ${OpenCV_LIBS} nlohmann_json::nlohmann_json Threads::Threads)
target_include_directories(semvis_dense SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})

semvis_add_test(MODULE dense NAME rectification SRCS rectification_test.cc DEPS semvis::dense)
semvis_add_test(MODULE dense NAME disparity SRCS disparity_test.cc DEPS semvis::dense)
semvis_add_test(MODULE dense NAME fusion SRCS fusion_test.cc DEPS semvis::dense)
semvis_add_test(MODULE dense NAME dense SRCS dense_test.cc DEPS semvis::dense)
semvis_add_test(MODULE dense NAME dense_io SRCS dense_io_test.cc DEPS semvis::dense)
semvis_add_test(MODULE dense NAME dense_report SRCS dense_report_test.cc DEPS semvis::dense)
semvis_add_benchmark(NAME dense SRCS dense_bench.cc DEPS semvis::dense)
