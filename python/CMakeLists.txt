# The Python module `semvis` (issue 15): the extension `_semvis` (pybind11, python/src/*.cc) and
# the pure-Python files python/semvis/*.py, laid out together in <build>/python/semvis/ so that
#   PYTHONPATH=<build>/python /usr/bin/python3 -c "import semvis"
# works after any build. Everything comes from Debian 12 (scripts/setup.sh): pybind11-dev,
# python3-dev, python3-numpy, python3-pytest, python3-matplotlib.
if(NOT DEFINED Python3_EXECUTABLE AND EXISTS /usr/bin/python3)
  # The pyenv `python3` on PATH lacks Debian's numpy and pytest; the module is built for Debian's.
  set(Python3_EXECUTABLE /usr/bin/python3)
endif()
find_package(Python3 3.9 REQUIRED COMPONENTS Interpreter Development.Module)
find_package(pybind11 2.10 CONFIG REQUIRED)

set(SEMVIS_PYTHON_DIR ${CMAKE_CURRENT_BINARY_DIR}/semvis)

# One file per layer, one PYBIND11_MODULE (module.cc).
pybind11_add_module(semvis_python MODULE NO_EXTRAS
  src/module.cc src/convert.cc src/core.cc src/lie.cc src/camera.cc src/mesh.cc
  src/microscope.cc src/calib.cc src/track.cc src/sfm.cc src/live.cc)
set_target_properties(semvis_python PROPERTIES OUTPUT_NAME _semvis
  LIBRARY_OUTPUT_DIRECTORY ${SEMVIS_PYTHON_DIR})
target_compile_options(semvis_python PRIVATE ${SEMVIS_WARNINGS})
# Only the layers bound here.
target_link_libraries(semvis_python PRIVATE semvis::core semvis::image_io semvis::lie semvis::camera semvis::mesh
  semvis::microscope semvis::features semvis::calib semvis::track semvis::live semvis::sfm
  nlohmann_json::nlohmann_json)

# The .py files are copied at build time (a changed file is copied again; a new one is picked up
# by the glob's re-check at build time).
file(GLOB semvis_python_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/semvis/*.py)
set(semvis_python_copies "")
foreach(source ${semvis_python_sources})
  get_filename_component(name ${source} NAME)
  add_custom_command(OUTPUT ${SEMVIS_PYTHON_DIR}/${name}
    COMMAND ${CMAKE_COMMAND} -E copy_if_different ${source} ${SEMVIS_PYTHON_DIR}/${name}
    DEPENDS ${source} COMMENT "python: ${name}" VERBATIM)
  list(APPEND semvis_python_copies ${SEMVIS_PYTHON_DIR}/${name})
endforeach()
add_custom_target(semvis_python_files ALL DEPENDS ${semvis_python_copies})
add_dependencies(semvis_python semvis_python_files)

# `cmake --install`: PREFIX/lib/python3.X/dist-packages/semvis, on Debian's /usr/bin/python3 path
# for the default prefix /usr/local.
set(SEMVIS_PYTHON_INSTALL_DIR lib/python${Python3_VERSION_MAJOR}.${Python3_VERSION_MINOR}/dist-packages/semvis
  CACHE STRING "Where `cmake --install` puts the Python package, relative to the prefix")
install(TARGETS semvis_python LIBRARY DESTINATION ${SEMVIS_PYTHON_INSTALL_DIR})
install(FILES ${semvis_python_sources} DESTINATION ${SEMVIS_PYTHON_INSTALL_DIR})

# pytest beside the bindings, one ctest per test file: python/<name>.
if(SEMVIS_BUILD_TESTS)
  file(GLOB semvis_python_tests CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/tests/test_*.py)
  foreach(test ${semvis_python_tests})
    get_filename_component(name ${test} NAME_WE)
    string(REGEX REPLACE "^test_" "" name ${name})
    add_test(NAME python/${name}
      COMMAND ${Python3_EXECUTABLE} -m pytest -q -p no:cacheprovider ${test}
      WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
    set_tests_properties(python/${name} PROPERTIES TIMEOUT 300 ENVIRONMENT
      "PYTHONPATH=${CMAKE_CURRENT_BINARY_DIR};SEMVIS_CLI=$<TARGET_FILE:semvis>;SEMVIS_SOURCE_DIR=${PROJECT_SOURCE_DIR};SEMVIS_SHARED_DIR=${PROJECT_SOURCE_DIR}/../shared;MPLBACKEND=Agg")
  endforeach()
endif()

# The C++ side of bench/python_overhead.py (tracking one frame N times, the same tracker).
if(SEMVIS_BUILD_BENCHMARKS)
  add_executable(bench_python_overhead bench/track_frame.cc)
  target_compile_options(bench_python_overhead PRIVATE ${SEMVIS_WARNINGS})
  target_link_libraries(bench_python_overhead PRIVATE semvis::track semvis::microscope nlohmann_json::nlohmann_json)
endif()
