# One helper each for a library, a test and a benchmark (STYLE.md, Build).

set(SEMVIS_WARNINGS -Wall -Wextra -Werror)
set_property(GLOBAL PROPERTY SEMVIS_MODULES "")

# semvis_add_library(NAME core SRCS a.cc b.cc DEPS semvis::lie PRIVATE_DEPS ...)
# Creates target semvis_<NAME>, alias semvis::<NAME>, exported as semvis::<NAME>.
function(semvis_add_library)
  cmake_parse_arguments(ARG "" "NAME" "SRCS;DEPS;PRIVATE_DEPS" ${ARGN})
  set(target semvis_${ARG_NAME})
  add_library(${target} ${ARG_SRCS})
  add_library(semvis::${ARG_NAME} ALIAS ${target})
  set_target_properties(${target} PROPERTIES EXPORT_NAME ${ARG_NAME} OUTPUT_NAME semvis_${ARG_NAME})
  target_compile_options(${target} PRIVATE ${SEMVIS_WARNINGS})
  target_include_directories(${target} PUBLIC
    $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/src> $<INSTALL_INTERFACE:include>)
  target_link_libraries(${target} PUBLIC ${ARG_DEPS} PRIVATE ${ARG_PRIVATE_DEPS})
  install(TARGETS ${target} EXPORT semvisTargets
    ARCHIVE DESTINATION lib LIBRARY DESTINATION lib RUNTIME DESTINATION bin)
  set_property(GLOBAL APPEND PROPERTY SEMVIS_MODULES ${target})
endfunction()

# semvis_add_test(MODULE core NAME check SRCS check_test.cc DEPS semvis::core)
# ctest name: <module>/<name>.
function(semvis_add_test)
  if(NOT SEMVIS_BUILD_TESTS)
    return()
  endif()
  cmake_parse_arguments(ARG "" "MODULE;NAME;TIMEOUT" "SRCS;DEPS;LABELS" ${ARGN})
  set(target test_${ARG_MODULE}_${ARG_NAME})
  add_executable(${target} ${ARG_SRCS})
  target_compile_options(${target} PRIVATE ${SEMVIS_WARNINGS})
  target_link_libraries(${target} PRIVATE ${ARG_DEPS} GTest::gtest GTest::gmock GTest::gtest_main)
  target_compile_definitions(${target} PRIVATE
    SEMVIS_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    SEMVIS_SHARED_DIR="${PROJECT_SOURCE_DIR}/../shared")
  add_test(NAME ${ARG_MODULE}/${ARG_NAME} COMMAND ${target})
  if(NOT ARG_TIMEOUT)
    set(ARG_TIMEOUT 300)
  endif()
  set_tests_properties(${ARG_MODULE}/${ARG_NAME} PROPERTIES TIMEOUT ${ARG_TIMEOUT})
  if(ARG_LABELS)
    set_tests_properties(${ARG_MODULE}/${ARG_NAME} PROPERTIES LABELS "${ARG_LABELS}")
  endif()
endfunction()

# semvis_add_benchmark(NAME lie SRCS lie_bench.cc DEPS semvis::lie)
function(semvis_add_benchmark)
  if(NOT SEMVIS_BUILD_BENCHMARKS)
    return()
  endif()
  cmake_parse_arguments(ARG "" "NAME" "SRCS;DEPS" ${ARGN})
  set(target bench_${ARG_NAME})
  add_executable(${target} ${ARG_SRCS})
  target_compile_options(${target} PRIVATE ${SEMVIS_WARNINGS})
  target_link_libraries(${target} PRIVATE ${ARG_DEPS} benchmark::benchmark)
endfunction()
