semvis_add_library(NAME track
  SRCS edge_search.cc smoothing.cc weights.cc visible_edges.cc leverage.cc constraints.cc tracker.cc tracker_io.cc overlay.cc force_sensing.cc
       constrained_lsq.cc
  DEPS semvis::core semvis::lie semvis::camera semvis::mesh semvis::render
  PRIVATE_DEPS nlohmann_json::nlohmann_json ${OpenCV_LIBS})
target_include_directories(semvis_track SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})

semvis_add_test(MODULE track NAME edge_search SRCS edge_search_test.cc DEPS semvis::track)
semvis_add_test(MODULE track NAME force_sensing SRCS force_sensing_test.cc DEPS semvis::track semvis::microscope)
semvis_add_test(MODULE track NAME constraints SRCS constraints_test.cc DEPS semvis::track)
semvis_add_test(MODULE track NAME scan_input SRCS scan_input_test.cc DEPS semvis::track semvis::microscope)
semvis_add_test(MODULE track NAME leverage SRCS leverage_test.cc DEPS semvis::track)
semvis_add_test(MODULE track NAME smoothing SRCS smoothing_test.cc DEPS semvis::track)
semvis_add_test(MODULE track NAME tracker SRCS tracker_test.cc DEPS semvis::track)
semvis_add_test(MODULE track NAME tracker_modes SRCS tracker_modes_test.cc DEPS semvis::track)
semvis_add_test(MODULE track NAME linked_tracking SRCS linked_tracking_test.cc DEPS semvis::track semvis::microscope)
semvis_add_test(MODULE track NAME constrained_lsq SRCS constrained_lsq_test.cc DEPS semvis::track)
semvis_add_test(MODULE track NAME constrained_lsq_alloc SRCS constrained_lsq_alloc_test.cc DEPS semvis::track)
if(TARGET test_track_constrained_lsq_alloc)
  target_link_options(test_track_constrained_lsq_alloc PRIVATE
    -Wl,--wrap=malloc,--wrap=calloc,--wrap=realloc,--wrap=free,--wrap=posix_memalign,--wrap=aligned_alloc)
endif()

semvis_add_benchmark(NAME track SRCS tracker_bench.cc
  DEPS semvis::track semvis::microscope nlohmann_json::nlohmann_json)
if(TARGET bench_track)
  target_compile_definitions(bench_track PRIVATE SEMVIS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endif()

semvis_add_benchmark(NAME track_constrained_lsq SRCS constrained_lsq_bench.cc DEPS semvis::track)

semvis_add_test(MODULE track NAME alloc SRCS tracker_alloc_test.cc DEPS semvis::track)
if(TARGET test_track_alloc)
  # Count std::malloc too (Eigen's dynamic matrices), not only operator new.
  target_link_options(test_track_alloc PRIVATE
    -Wl,--wrap=malloc,--wrap=calloc,--wrap=realloc,--wrap=free,--wrap=posix_memalign,--wrap=aligned_alloc)
endif()

# ROI planning (sec. 4.6) plans requests for a ScanController, so track links the microscope layer.
target_sources(semvis_track PRIVATE region_planner.cc)
target_link_libraries(semvis_track PUBLIC semvis::microscope)
semvis_add_test(MODULE track NAME region_planner SRCS region_planner_test.cc DEPS semvis::track semvis::microscope)
semvis_add_benchmark(NAME track_region_planner SRCS region_planner_bench.cc DEPS semvis::track semvis::microscope)
if(TARGET bench_track_region_planner)
  target_compile_definitions(bench_track_region_planner PRIVATE SEMVIS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endif()
# Global re-acquisition after a loss (issue 13 item 4).
target_sources(semvis_track PRIVATE reacquire.cc)
semvis_add_test(MODULE track NAME reacquire SRCS reacquire_test.cc DEPS semvis::track semvis::microscope)
semvis_add_benchmark(NAME track_reacquire SRCS reacquire_bench.cc DEPS semvis::track semvis::microscope)
if(TARGET bench_track_reacquire)
  target_compile_definitions(bench_track_reacquire PRIVATE SEMVIS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endif()
semvis_add_test(MODULE track NAME edge_profile_tracking SRCS edge_profile_tracking_test.cc DEPS semvis::track semvis::microscope)
