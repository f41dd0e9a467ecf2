# Metrology on point clouds (issue 17, item 4): reference plane, height maps, ISO 25178 /
# ISO 5436-1 measurements, float TIFF and false-colour PNG files. Uses core only.
semvis_add_library(NAME metrology
  SRCS height_map.cc surface_metrics.cc height_map_io.cc
  DEPS semvis::core Eigen3::Eigen
  PRIVATE_DEPS semvis::image_io TIFF::TIFF nlohmann_json::nlohmann_json ${OpenCV_LIBS})
target_include_directories(semvis_metrology SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})

semvis_add_test(MODULE metrology NAME metrology
  SRCS height_map_test.cc surface_metrics_test.cc height_map_io_test.cc
  DEPS semvis::metrology TIFF::TIFF)
semvis_add_benchmark(NAME metrology SRCS height_map_bench.cc DEPS semvis::metrology)
