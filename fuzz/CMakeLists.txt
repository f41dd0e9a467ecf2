# libFuzzer targets (SEMVIS_BUILD_FUZZERS=ON, clang only; scripts/fuzz.sh drives them).
# The semvis sources each fuzzer needs are compiled here with the sanitizers, as static
# libraries, so that only the objects a fuzzer uses are linked into it (no Ceres, no CGAL).
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "SEMVIS_BUILD_FUZZERS needs clang (CXX=clang++), found ${CMAKE_CXX_COMPILER_ID}")
endif()

set(SEMVIS_FUZZ_FLAGS -fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined
    -fno-omit-frame-pointer -g)
set(SEMVIS_FUZZ_SRC ${PROJECT_SOURCE_DIR}/src/semvis)

# semvis_fuzz_library(NAME x SRCS a.cc ... DEPS ...): sanitized sources of semvis.
function(semvis_fuzz_library)
  cmake_parse_arguments(ARG "" "NAME" "SRCS;DEPS" ${ARGN})
  list(TRANSFORM ARG_SRCS PREPEND ${SEMVIS_FUZZ_SRC}/)
  add_library(${ARG_NAME} STATIC ${ARG_SRCS})
  target_include_directories(${ARG_NAME} PUBLIC ${PROJECT_SOURCE_DIR}/src)
  target_compile_options(${ARG_NAME} PRIVATE ${SEMVIS_WARNINGS} ${SEMVIS_FUZZ_FLAGS})
  target_link_libraries(${ARG_NAME} PUBLIC Eigen3::Eigen nlohmann_json::nlohmann_json ${ARG_DEPS})
endfunction()

# Core without image_io (OpenCV), lie and the mesh layer without model_from_mask (OpenCV).
semvis_fuzz_library(NAME semvis_fuzz_mesh
  SRCS core/check.cc core/log.cc core/file.cc core/paths.cc lie/so3.cc lie/se3.cc lie/se2.cc
       mesh/mesh.cc mesh/stl.cc mesh/generators.cc)
semvis_fuzz_library(NAME semvis_fuzz_camera
  SRCS camera/camera.cc camera/sem_optics.cc camera/camera_io.cc DEPS semvis_fuzz_mesh)
# SEM files: sem_tiff.cc reads non-TIFF images through core/image_io.cc (OpenCV, not
# instrumented; the fuzzer feeds TIFF bytes only).
semvis_fuzz_library(NAME semvis_fuzz_sem_files
  SRCS core/image_io.cc core/image_codecs.cc microscope/sem_metadata.cc microscope/sem_tiff.cc
  DEPS semvis_fuzz_mesh TIFF::TIFF PNG::PNG JPEG::JPEG ${OpenCV_LIBS})
target_include_directories(semvis_fuzz_sem_files SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
semvis_fuzz_library(NAME semvis_fuzz_render SRCS render/bvh.cc render/raster.cc
  DEPS semvis_fuzz_camera)
semvis_fuzz_library(NAME semvis_fuzz_scenario
  SRCS microscope/scan.cc microscope/timing.cc
       microscope/trajectory.cc microscope/contrast.cc microscope/scene.cc
       microscope/simulated_sem.cc microscope/scan_faults.cc microscope/scenario.cc
  DEPS semvis_fuzz_render)
semvis_fuzz_library(NAME semvis_fuzz_track
  SRCS track/edge_search.cc track/smoothing.cc track/weights.cc track/visible_edges.cc
       track/leverage.cc track/constraints.cc track/tracker.cc track/tracker_io.cc
       track/constrained_lsq.cc
  DEPS semvis_fuzz_render)
semvis_fuzz_library(NAME semvis_fuzz_sfm
  SRCS sfm/measurement_matrix.cc sfm/export.cc DEPS semvis_fuzz_mesh)

# semvis_add_fuzzer(NAME x DEPS lib): fuzz/x_fuzzer.cc -> x_fuzzer.
function(semvis_add_fuzzer)
  cmake_parse_arguments(ARG "" "NAME" "DEPS" ${ARGN})
  set(target ${ARG_NAME}_fuzzer)
  add_executable(${target} ${target}.cc)
  target_compile_options(${target} PRIVATE ${SEMVIS_WARNINGS} -fsanitize=fuzzer,address,undefined
    -fno-sanitize-recover=undefined -fno-omit-frame-pointer -g)
  target_link_options(${target} PRIVATE -fsanitize=fuzzer,address,undefined)
  target_link_libraries(${target} PRIVATE ${ARG_DEPS})
  set_property(GLOBAL APPEND PROPERTY SEMVIS_FUZZERS ${target})
endfunction()

semvis_add_fuzzer(NAME stl DEPS semvis_fuzz_mesh)
semvis_add_fuzzer(NAME sem_tiff DEPS semvis_fuzz_sem_files)
semvis_add_fuzzer(NAME image DEPS semvis_fuzz_sem_files)
semvis_add_fuzzer(NAME sem_metadata DEPS semvis_fuzz_sem_files)
semvis_add_fuzzer(NAME camera_json DEPS semvis_fuzz_camera)
semvis_add_fuzzer(NAME pose_json DEPS semvis_fuzz_camera)
semvis_add_fuzzer(NAME scenario DEPS semvis_fuzz_scenario)
semvis_add_fuzzer(NAME tracker_options DEPS semvis_fuzz_track)
semvis_add_fuzzer(NAME constraints DEPS semvis_fuzz_track)
semvis_add_fuzzer(NAME measurement_matrix DEPS semvis_fuzz_sfm)
semvis_add_fuzzer(NAME ply DEPS semvis_fuzz_sfm)

get_property(semvis_fuzzers GLOBAL PROPERTY SEMVIS_FUZZERS)
add_custom_target(fuzzers DEPENDS ${semvis_fuzzers})
