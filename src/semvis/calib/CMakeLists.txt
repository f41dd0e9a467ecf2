# Target-free SEM calibration (thesis ch. 3): a tilt series -> f, principal point, regime,
# distortion (sec. 3.4); OpenCV and Ceres stay private.
semvis_add_library(NAME calib
  SRCS calibration.cc calibration_source.cc drift.cc optics_fit.cc tilt_matching.cc tilt_calibration.cc
  DEPS semvis::core semvis::lie semvis::camera semvis::microscope semvis::features Eigen3::Eigen
  PRIVATE_DEPS nlohmann_json::nlohmann_json ${OpenCV_LIBS} Ceres::ceres)
target_include_directories(semvis_calib SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
target_compile_definitions(semvis_calib PRIVATE SEMVIS_VERSION_STRING="${PROJECT_VERSION}")

semvis_add_test(MODULE calib NAME calibration SRCS calibration_test.cc DEPS semvis::calib)
semvis_add_test(MODULE calib NAME tilt_calibration SRCS tilt_calibration_test.cc
  DEPS semvis::calib semvis::microscope semvis::render ${OpenCV_LIBS})
semvis_add_test(MODULE calib NAME drift SRCS drift_test.cc DEPS semvis::calib semvis::microscope)
semvis_add_test(MODULE calib NAME optics_fit SRCS optics_fit_test.cc DEPS semvis::calib)
semvis_add_test(MODULE calib NAME calibration_source SRCS calibration_source_test.cc DEPS semvis::calib semvis::microscope)
semvis_add_benchmark(NAME drift SRCS drift_bench.cc DEPS semvis::calib semvis::microscope)
