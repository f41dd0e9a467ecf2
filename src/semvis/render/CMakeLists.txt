semvis_add_library(NAME render
  SRCS bvh.cc raster.cc ray_caster.cc
  DEPS semvis::core semvis::lie semvis::camera semvis::mesh Eigen3::Eigen)

semvis_add_test(MODULE render NAME raster SRCS raster_test.cc DEPS semvis::render)
semvis_add_test(MODULE render NAME bvh SRCS bvh_test.cc DEPS semvis::render)
semvis_add_benchmark(NAME render SRCS render_bench.cc DEPS semvis::render)
