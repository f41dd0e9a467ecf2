# The `semvis` command line: one table from subcommand to RunX (main.cc).
add_executable(semvis main.cc cli.cc camera_command.cc scan_time_command.cc info_command.cc
  model_command.cc mesh_info_command.cc simulate_command.cc
  track_command.cc live_command.cc serve_command.cc plot_command.cc plot_util.cc python_plots.cc force_command.cc factorize_command.cc reconstruct_command.cc
  dense_command.cc
  drift_command.cc optics_fit_command.cc calibrate_command.cc profile_command.cc)
target_compile_options(semvis PRIVATE ${SEMVIS_WARNINGS})
target_link_libraries(semvis PRIVATE semvis::semvis CLI11::CLI11 nlohmann_json::nlohmann_json ${OpenCV_LIBS})
target_include_directories(semvis SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
# The figures' matplotlib script in the source tree (python_plots.h; SEMVIS_PLOTS_PY overrides it).
target_compile_definitions(semvis PRIVATE SEMVIS_PLOTS_PY="${PROJECT_SOURCE_DIR}/python/semvis/plots.py")
install(TARGETS semvis RUNTIME DESTINATION bin)

# `semvis live` at the command line: bad input (exit 2, one line, no output) and a short session.
if(SEMVIS_BUILD_TESTS)
  add_test(NAME apps/live_cli COMMAND bash ${PROJECT_SOURCE_DIR}/tests/cli/live_cli_test.sh $<TARGET_FILE:semvis>
           ${PROJECT_SOURCE_DIR})
  # `semvis serve`: bad input (exit 2, one line), a port in use (exit 1), SIGTERM (exit 0).
  add_test(NAME apps/serve_cli COMMAND bash ${PROJECT_SOURCE_DIR}/tests/cli/serve_cli_test.sh $<TARGET_FILE:semvis>
           ${PROJECT_SOURCE_DIR})
  # `semvis drift`, `semvis optics-fit`, --calibration: bad input exit 2 with one line, a simulated
  # 10 nm/min drift and 12 synthetic calibrations with one outlier.
  add_test(NAME apps/calib_cli COMMAND bash ${PROJECT_SOURCE_DIR}/tests/cli/calib_cli_test.sh $<TARGET_FILE:semvis>
           ${PROJECT_SOURCE_DIR})
  # `semvis plot`: matplotlib's figure, the raster fallback without Python, bad input.
  add_test(NAME apps/plot_cli COMMAND bash ${PROJECT_SOURCE_DIR}/tests/cli/plot_cli_test.sh $<TARGET_FILE:semvis>
           ${PROJECT_SOURCE_DIR})
  # python/semvis/plots.py (every figure kind, its numbers and bad input) with Debian's matplotlib.
  set(SEMVIS_PLOTS_PYTHON /usr/bin/python3 CACHE FILEPATH "Python with matplotlib, numpy and pytest for python/plots")
  execute_process(COMMAND ${SEMVIS_PLOTS_PYTHON} -c "import matplotlib, numpy, pytest"
                  RESULT_VARIABLE semvis_plots_python_missing OUTPUT_QUIET ERROR_QUIET)
  if(semvis_plots_python_missing EQUAL 0)
    add_test(NAME python/plots COMMAND ${SEMVIS_PLOTS_PYTHON} -m pytest -q -p no:cacheprovider
             ${PROJECT_SOURCE_DIR}/python/tests_plots)
    set_tests_properties(python/plots PROPERTIES ENVIRONMENT PYTHONDONTWRITEBYTECODE=1 TIMEOUT 300)
  else()
    message(STATUS "python/plots left out: ${SEMVIS_PLOTS_PYTHON} lacks matplotlib, numpy or pytest")
  endif()
  # `semvis profile`: a float TIFF from Pillow, profile / Sa, Sq / step height, bad input exit 2.
  add_test(NAME apps/profile_cli COMMAND bash ${PROJECT_SOURCE_DIR}/tests/cli/profile_cli_test.sh $<TARGET_FILE:semvis>)
  # `semvis dense`: bad input (exit 2, one line, no dense.ply), a stopped run, and the real brassica and
  # pollen-a series: >= 300,000 points at a mean reprojection consistency <= 0.5 px (issue 17).
  add_test(NAME apps/dense_cli COMMAND bash ${PROJECT_SOURCE_DIR}/tests/cli/dense_cli_test.sh $<TARGET_FILE:semvis>
           ${PROJECT_SOURCE_DIR})
  set_tests_properties(apps/dense_cli PROPERTIES TIMEOUT 600)
  # `semvis reconstruct` outputs (issue 17): every file with the defaults on real brassica; no
  # mesh.ply, the reason and the other files when the mesh budget is spent; byte-identical files
  # from a second run and from --threads 1; bad budgets exit 2.
  add_test(NAME apps/reconstruct_cli COMMAND bash ${PROJECT_SOURCE_DIR}/tests/cli/reconstruct_cli_test.sh
           $<TARGET_FILE:semvis> ${PROJECT_SOURCE_DIR})
  set_tests_properties(apps/reconstruct_cli PROPERTIES TIMEOUT 600)
  # `semvis calibrate`: bad input (exit 2, one line, no calib.json) and a simulated tilt series.
  add_test(NAME apps/calibrate_cli COMMAND bash ${PROJECT_SOURCE_DIR}/tests/cli/calibrate_cli_test.sh
           $<TARGET_FILE:semvis> ${PROJECT_SOURCE_DIR})
endif()
