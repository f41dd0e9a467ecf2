semvis_add_library(NAME microscope
  SRCS scan.cc timing.cc sem_metadata.cc sem_tiff.cc replay.cc
    trajectory.cc contrast.cc scene.cc simulated_sem.cc scenario.cc scan_faults.cc
  DEPS semvis::core semvis::lie semvis::camera semvis::mesh semvis::render
  PRIVATE_DEPS semvis::image_io TIFF::TIFF nlohmann_json::nlohmann_json)

semvis_add_test(MODULE microscope NAME scan SRCS scan_test.cc timing_test.cc DEPS semvis::microscope)
semvis_add_test(MODULE microscope NAME sem_files SRCS sem_metadata_test.cc sem_tiff_test.cc
  DEPS semvis::microscope TIFF::TIFF nlohmann_json::nlohmann_json)
semvis_add_test(MODULE microscope NAME replay SRCS replay_test.cc DEPS semvis::microscope)

semvis_add_test(MODULE microscope NAME simulated_sem
  SRCS trajectory_test.cc contrast_test.cc simulated_sem_test.cc
  DEPS semvis::microscope ${OpenCV_LIBS})
if(TARGET test_microscope_simulated_sem)
  target_include_directories(test_microscope_simulated_sem SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
endif()
semvis_add_test(MODULE microscope NAME scenario SRCS scenario_test.cc DEPS semvis::microscope)
semvis_add_test(MODULE microscope NAME scan_faults SRCS scan_faults_test.cc DEPS semvis::microscope)
semvis_add_benchmark(NAME simsem SRCS simulated_sem_bench.cc DEPS semvis::microscope)
