# The live loop scan -> track -> plan -> scan (thesis sec. 4.6) over any ScanController.
semvis_add_library(NAME live
  SRCS live_session.cc live_io.cc
  DEPS semvis::track semvis::microscope
  PRIVATE_DEPS nlohmann_json::nlohmann_json)
semvis_add_test(MODULE live NAME live_session SRCS live_session_test.cc DEPS semvis::live)
if(TARGET test_live_live_session)
  target_compile_definitions(test_live_live_session PRIVATE SEMVIS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endif()
semvis_add_benchmark(NAME live SRCS live_bench.cc DEPS semvis::live)
if(TARGET bench_live)
  target_compile_definitions(bench_live PRIVATE SEMVIS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endif()
