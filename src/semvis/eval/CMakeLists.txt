# Evaluation programs: the acceptance figures of the docs on simulated and real series
# (minutes each, so not ctests). Built with the project, as `make test` builds it, and never
# installed; they may use any layer, the simulator included.

# Issue 5 acceptance figures of the reconstruction (docs/reconstruction_results.md).
if(TARGET semvis_sfm AND TARGET semvis_microscope)
  add_executable(semvis_sfm_eval sfm_eval.cc)
  target_link_libraries(semvis_sfm_eval PRIVATE semvis::sfm semvis::microscope semvis::render)
  target_compile_options(semvis_sfm_eval PRIVATE ${SEMVIS_WARNINGS})
endif()

# Issue 14 calibration figures (docs/calibration_results.md): Table 3.1, Fig. 3.11, speed.
if(TARGET semvis_calib AND TARGET semvis_microscope)
  add_executable(semvis_calib_eval calib_eval.cc)
  target_link_libraries(semvis_calib_eval PRIVATE semvis::calib semvis::microscope)
  target_compile_options(semvis_calib_eval PRIVATE ${SEMVIS_WARNINGS})
  target_compile_definitions(semvis_calib_eval PRIVATE SEMVIS_EVAL_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endif()

# Issue 4 tracking figures on the simulated SEM (docs/tracking_results.md).
if(TARGET semvis_track AND TARGET semvis_microscope)
  add_executable(semvis_track_eval track_eval.cc)
  target_link_libraries(semvis_track_eval PRIVATE semvis::track semvis::microscope)
  target_compile_options(semvis_track_eval PRIVATE ${SEMVIS_WARNINGS})
endif()

# Issue 13 figures of the live loop on the simulated SEM (docs/live_results.md).
if(TARGET semvis_live)
  add_executable(semvis_live_eval live_eval.cc)
  target_link_libraries(semvis_live_eval PRIVATE semvis::live semvis::microscope)
  target_compile_options(semvis_live_eval PRIVATE ${SEMVIS_WARNINGS})
  target_compile_definitions(semvis_live_eval PRIVATE SEMVIS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endif()

# Issue 17 dense accuracy on simulated relief (docs/dense_results.md): step heights, sphere
# radius, groove walls, surface distance, dense / sparse points. With the dense layer when it is
# built (it must come before eval in src/semvis/CMakeLists.txt), else on the sparse points.
if(TARGET semvis_sfm AND TARGET semvis_microscope AND TARGET semvis_metrology)
  add_executable(semvis_dense_eval dense_eval.cc)
  target_link_libraries(semvis_dense_eval PRIVATE semvis::sfm semvis::microscope semvis::render semvis::metrology)
  if(TARGET semvis_dense)
    target_link_libraries(semvis_dense_eval PRIVATE semvis::dense)
    target_compile_definitions(semvis_dense_eval PRIVATE SEMVIS_EVAL_WITH_DENSE)
  endif()
  target_compile_options(semvis_dense_eval PRIVATE ${SEMVIS_WARNINGS})
endif()
