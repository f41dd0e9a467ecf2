# libFuzzer targets (SEMVIS_BUILD_FUZZERS=ON, clang only; scripts/fuzz.sh drives them).
# The sanitizer flags are set for the whole build folder before any target, so that the
# semvis sources the fuzzer needs are compiled with them too.
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "SEMVIS_BUILD_FUZZERS needs clang (CXX=clang++), found ${CMAKE_CXX_COMPILER_ID}")
endif()

set(SEMVIS_FUZZ_FLAGS -fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined
    -fno-omit-frame-pointer -g)
set(SEMVIS_FUZZ_SRC ${PROJECT_SOURCE_DIR}/src/semvis)

# The mesh layer and what it needs, built here with the sanitizers (no OpenCV:
# model_from_mask is not fuzzed).
add_library(semvis_fuzz_mesh STATIC
  ${SEMVIS_FUZZ_SRC}/core/check.cc
  ${SEMVIS_FUZZ_SRC}/core/log.cc
  ${SEMVIS_FUZZ_SRC}/core/file.cc
  ${SEMVIS_FUZZ_SRC}/lie/so3.cc
  ${SEMVIS_FUZZ_SRC}/lie/se3.cc
  ${SEMVIS_FUZZ_SRC}/mesh/mesh.cc
  ${SEMVIS_FUZZ_SRC}/mesh/stl.cc)
target_include_directories(semvis_fuzz_mesh PUBLIC ${PROJECT_SOURCE_DIR}/src)
target_compile_options(semvis_fuzz_mesh PRIVATE ${SEMVIS_WARNINGS} ${SEMVIS_FUZZ_FLAGS})
target_link_libraries(semvis_fuzz_mesh PUBLIC Eigen3::Eigen)

add_executable(stl_fuzzer stl_fuzzer.cc)
target_compile_options(stl_fuzzer PRIVATE ${SEMVIS_WARNINGS} -fsanitize=fuzzer,address,undefined
  -fno-sanitize-recover=undefined -fno-omit-frame-pointer -g)
target_link_options(stl_fuzzer PRIVATE -fsanitize=fuzzer,address,undefined)
target_link_libraries(stl_fuzzer PRIVATE semvis_fuzz_mesh)
