# The live loop scan -> track -> plan -> scan (thesis sec. 4.6) over any ScanController.
semvis_add_library(NAME live
  SRCS live_session.cc
  DEPS semvis::track semvis::microscope)
semvis_add_test(MODULE live NAME live_session SRCS live_session_test.cc DEPS semvis::live)
if(TARGET test_live_live_session)
  target_compile_definitions(test_live_live_session PRIVATE SEMVIS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endif()
semvis_add_benchmark(NAME live SRCS live_bench.cc DEPS semvis::live)
if(TARGET bench_live)
  target_compile_definitions(bench_live PRIVATE SEMVIS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endif()
# Issue 13 acceptance figures of the live loop on the simulated SEM (not a ctest: minutes of run time).
add_executable(semvis_live_eval live_eval.cc)
target_link_libraries(semvis_live_eval PRIVATE semvis::live semvis::microscope)
target_compile_options(semvis_live_eval PRIVATE ${SEMVIS_WARNINGS})
target_compile_definitions(semvis_live_eval PRIVATE SEMVIS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
