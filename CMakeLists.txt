cmake_minimum_required(VERSION 3.25)
project(semvis VERSION 0.1.0 LANGUAGES CXX)

option(SEMVIS_BUILD_TESTS "Build the unit tests" ON)
option(SEMVIS_BUILD_BENCHMARKS "Build the Google Benchmark targets" ON)
option(SEMVIS_BUILD_FUZZERS "Build libFuzzer targets (needs clang)" OFF)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

find_program(SEMVIS_CCACHE ccache)
if(SEMVIS_CCACHE AND NOT CMAKE_CXX_COMPILER_LAUNCHER)  # a launcher given on the command line wins
  set(CMAKE_CXX_COMPILER_LAUNCHER ${SEMVIS_CCACHE})
endif()

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(TIFF REQUIRED)
# core/image_codecs.cc decodes PNG and JPEG itself, to check sizes first and keep the messages.
find_package(PNG REQUIRED)
find_package(JPEG REQUIRED)
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs features2d calib3d)
find_package(Ceres 2.1 REQUIRED)  # sfm/bundle_adjustment.cc
# CGAL 5.5 is header-only; only sfm/surface_mesh.cc includes it (see src/semvis/sfm/CMakeLists.txt).
set(CGAL_DO_NOT_WARN_ABOUT_CMAKE_BUILD_TYPE TRUE)
find_package(CGAL 5.5 REQUIRED)
if(SEMVIS_BUILD_TESTS)
  find_package(GTest REQUIRED)
  enable_testing()
endif()
if(SEMVIS_BUILD_BENCHMARKS)
  find_package(benchmark REQUIRED)
endif()

list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(SemvisHelpers)

add_subdirectory(src/semvis)
# The Python module `semvis` (python/README in README.md): pybind11 and /usr/bin/python3 from Debian.
option(SEMVIS_BUILD_PYTHON "Build the Python module (pybind11)" ON)
if(SEMVIS_BUILD_PYTHON)
  add_subdirectory(python)
endif()
if(SEMVIS_BUILD_FUZZERS)
  add_subdirectory(fuzz)
endif()
# The viewer page's browser test (tests/web): node, npm and Chromium from scripts/setup.sh.
option(SEMVIS_BUILD_WEB_TESTS "Test the viewer page in headless Chromium" ON)
if(SEMVIS_BUILD_TESTS AND SEMVIS_BUILD_WEB_TESTS)
  add_subdirectory(tests/web)
endif()

# What `make demo` runs (scripts/demo.sh): the CLI and, when built, the Python module.
add_custom_target(semvis_demo_programs)
add_dependencies(semvis_demo_programs semvis)
if(TARGET semvis_python)
  add_dependencies(semvis_demo_programs semvis_python)
endif()

# Optional side-by-side benchmark with ViSP's edge tracker (bench/visp/README.md).
option(SEMVIS_WITH_VISP "Build the ViSP comparison" ON)
if(SEMVIS_WITH_VISP)
  # VISPConfig.cmake sets CMAKE_CXX_STANDARD 17 and appends -fopenmp to CMAKE_CXX_FLAGS: keep
  # those out of our scope.
  block(SCOPE_FOR VARIABLES PROPAGATE VISP_FOUND VISP_INCLUDE_DIRS VISP_LIBRARIES)
    find_package(VISP QUIET)
  endblock()
  if(VISP_FOUND)
    add_subdirectory(bench/visp)
  endif()
endif()

# Install and export so that users can find_package(semvis CONFIG).
include(CMakePackageConfigHelpers)
# src/semvis/eval holds the evaluation programs and their helpers: never installed.
# Test helpers (*test_util.h) are not part of the installed API.
install(DIRECTORY src/semvis DESTINATION include FILES_MATCHING PATTERN "*.h"
  PATTERN "eval" EXCLUDE PATTERN "*test_util.h" EXCLUDE)
# One export file per module (semvis_<module>Targets.cmake) and the table of their
# dependencies, so that find_package(semvis COMPONENTS ...) loads only what it needs.
semvis_write_components(${CMAKE_CURRENT_BINARY_DIR}/semvisComponents.cmake)
configure_package_config_file(cmake/semvisConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/semvisConfig.cmake INSTALL_DESTINATION lib/cmake/semvis)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/semvisConfigVersion.cmake
  COMPATIBILITY SameMajorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/semvisConfig.cmake
  ${CMAKE_CURRENT_BINARY_DIR}/semvisConfigVersion.cmake ${CMAKE_CURRENT_BINARY_DIR}/semvisComponents.cmake
  DESTINATION lib/cmake/semvis)

# The installed package, moved after installing, serves a consumer of `lie camera` alone
# (tests/package/package_test.sh).
if(SEMVIS_BUILD_TESTS)
  add_test(NAME package/consumer
    COMMAND bash ${PROJECT_SOURCE_DIR}/tests/package/package_test.sh ${PROJECT_BINARY_DIR} ${PROJECT_SOURCE_DIR})
  set_tests_properties(package/consumer PROPERTIES TIMEOUT 300)
  # Every subcommand against bad input (tests/cli/bad_input_matrix.sh).
  add_test(NAME apps/bad_input_matrix
    COMMAND bash ${PROJECT_SOURCE_DIR}/tests/cli/bad_input_matrix.sh $<TARGET_FILE:semvis>
            ${PROJECT_SOURCE_DIR})
  set_tests_properties(apps/bad_input_matrix PROPERTIES TIMEOUT 900)
  # docs/architecture.md matches the code: every header listed, no layer using a lower one.
  find_program(SEMVIS_ARCH_PYTHON python3 HINTS /usr/bin)
  add_test(NAME architecture/layers
    COMMAND ${SEMVIS_ARCH_PYTHON} ${PROJECT_SOURCE_DIR}/tests/architecture/architecture_test.py
            ${PROJECT_SOURCE_DIR})
endif()
