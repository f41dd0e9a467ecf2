semvis_add_library(NAME mesh
  SRCS mesh.cc stl.cc cao.cc generators.cc model_from_mask.cc
  DEPS semvis::core semvis::lie Eigen3::Eigen
  PRIVATE_DEPS semvis::image_io ${OpenCV_LIBS})
target_include_directories(semvis_mesh SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})

semvis_add_test(MODULE mesh NAME mesh SRCS mesh_test.cc DEPS semvis::mesh)
semvis_add_test(MODULE mesh NAME stl SRCS stl_test.cc DEPS semvis::mesh)
semvis_add_test(MODULE mesh NAME cao SRCS cao_test.cc DEPS semvis::mesh)
semvis_add_test(MODULE mesh NAME generators SRCS generators_test.cc DEPS semvis::mesh)
semvis_add_test(MODULE mesh NAME model_from_mask SRCS model_from_mask_test.cc DEPS semvis::mesh)

semvis_add_benchmark(NAME mesh SRCS mesh_bench.cc DEPS semvis::mesh)
