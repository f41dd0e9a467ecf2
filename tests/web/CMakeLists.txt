# The viewer page in a real browser (issue 18): headless Chromium from Debian driven by
# playwright-core from npm; run_viewer_test.sh does its own set-up (npm ci, a brassica
# reconstruction) and leaves screenshots under tests/web/work/artefacts in the build folder.
# Serial: the test watches frame rates, which parallel tests would distort.
add_test(NAME web/viewer
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/run_viewer_test.sh $<TARGET_FILE:semvis>
                 ${PROJECT_SOURCE_DIR} ${CMAKE_CURRENT_BINARY_DIR}/work)
set_tests_properties(web/viewer PROPERTIES TIMEOUT 300 RUN_SERIAL TRUE)
