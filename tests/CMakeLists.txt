# Unit tests mirror the modules; closed-loop tests (sim + recon + eval) live in integration/.
function(sltwin_test name)
  cmake_parse_arguments(T "" "LABEL" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${T_SOURCES})
  target_link_libraries(${name} PRIVATE ${T_LIBS} Catch2::Catch2WithMain)
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_compile_definitions(${name} PRIVATE SLTWIN_TEST_TMP="${CMAKE_CURRENT_BINARY_DIR}/tmp")
  sltwin_target_defaults(${name})
  add_test(NAME ${name} COMMAND ${name})
  set_tests_properties(${name} PROPERTIES LABELS "${T_LABEL}")
endfunction()

sltwin_test(test_core LABEL unit SOURCES unit/test_core.cpp LIBS sltwin::core)
sltwin_test(test_output LABEL unit SOURCES unit/test_output.cpp LIBS sltwin::core)
sltwin_test(test_calib LABEL unit SOURCES unit/test_calib.cpp LIBS sltwin::calib opencv_core)
sltwin_test(test_calibrate LABEL unit SOURCES unit/test_calibrate.cpp LIBS sltwin::calib sltwin::core)
sltwin_test(test_mesh LABEL unit SOURCES unit/test_mesh.cpp LIBS sltwin::mesh sltwin::scenes)
sltwin_test(test_recon LABEL unit SOURCES unit/test_recon.cpp LIBS sltwin::recon)
sltwin_test(test_pose LABEL unit SOURCES unit/test_pose.cpp LIBS sltwin::pose sltwin::mesh)
# Physics checks against closed forms (PHYSICS.md): ctest -L physics
sltwin_test(test_materials LABEL physics SOURCES unit/test_materials.cpp LIBS sltwin::materials)

if(SLTWIN_WITH_SIM)
  sltwin_test(test_sim LABEL unit SOURCES unit/test_sim.cpp LIBS sltwin::sim sltwin::scenes)
  sltwin_test(test_spectral LABEL physics SOURCES unit/test_spectral.cpp LIBS sltwin::sim)
  sltwin_test(test_speckle LABEL physics SOURCES unit/test_speckle.cpp LIBS sltwin::sim sltwin::scenes)
  sltwin_test(test_motion LABEL physics SOURCES unit/test_motion.cpp LIBS sltwin::sim sltwin::scenes)
  sltwin_test(test_closed_loop LABEL integration SOURCES integration/test_closed_loop.cpp
    LIBS sltwin::sim sltwin::scenes sltwin::recon sltwin::eval)
  sltwin_test(test_zncc_equality LABEL integration SOURCES integration/test_zncc_equality.cpp
    LIBS sltwin::sim sltwin::scenes sltwin::recon)
  sltwin_test(test_precision_theory LABEL physics SOURCES integration/test_precision_theory.cpp
    LIBS sltwin::sim sltwin::scenes sltwin::recon)
  sltwin_test(test_calibration_loop LABEL integration SOURCES integration/test_calibration_loop.cpp
    LIBS sltwin::sim sltwin::calib sltwin::scenes)
  sltwin_test(test_localize LABEL integration SOURCES integration/test_localize.cpp
    LIBS sltwin::sim sltwin::scenes sltwin::recon sltwin::pose sltwin::pose_pcl)
  sltwin_test(test_cli LABEL integration SOURCES integration/test_cli.cpp LIBS sltwin::sim sltwin::scenes)
  target_compile_definitions(test_cli PRIVATE SLTWIN_EXE="$<TARGET_FILE:sltwin>")
  add_dependencies(test_cli sltwin)
  # The hardware path on loopback (its own main: it enters a private network namespace first).
  add_executable(test_live integration/test_live.cpp)
  target_link_libraries(test_live PRIVATE sltwin::live sltwin::calib Catch2::Catch2)
  if(SLTWIN_HAVE_ARAVIS)
    target_link_libraries(test_live PRIVATE PkgConfig::ARAVIS)
    target_compile_definitions(test_live PRIVATE SLTWIN_HAVE_ARAVIS)
  endif()
  target_include_directories(test_live PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_compile_definitions(test_live PRIVATE SLTWIN_TEST_TMP="${CMAKE_CURRENT_BINARY_DIR}/tmp" SLTWIN_EXE="$<TARGET_FILE:sltwin>")
  sltwin_target_defaults(test_live)
  add_dependencies(test_live sltwin)
  add_test(NAME test_live COMMAND test_live)
  set_tests_properties(test_live PROPERTIES LABELS integration TIMEOUT 600)
  # The studies at their --quick size (and the reports they leave for the browser check).
  sltwin_test(test_bad_inputs LABEL integration SOURCES integration/test_bad_inputs.cpp LIBS sltwin::core yaml-cpp opencv_imgcodecs)
  target_compile_definitions(test_bad_inputs PRIVATE SLTWIN_EXE="$<TARGET_FILE:sltwin>")
  add_dependencies(test_bad_inputs sltwin)
  # The pattern code's unique window through the command line (docs/studies.md).
  sltwin_test(test_code_window LABEL integration SOURCES integration/test_code_window.cpp LIBS sltwin::eval sltwin::core)
  target_compile_definitions(test_code_window PRIVATE SLTWIN_EXE="$<TARGET_FILE:sltwin>")
  add_dependencies(test_code_window sltwin)
  sltwin_test(test_dataset LABEL integration SOURCES integration/test_dataset.cpp LIBS sltwin::core)
  target_compile_definitions(test_dataset PRIVATE SLTWIN_EXE="$<TARGET_FILE:sltwin>")
  add_dependencies(test_dataset sltwin)
  sltwin_test(test_studies LABEL integration SOURCES integration/test_studies.cpp LIBS sltwin::core)
  target_compile_definitions(test_studies PRIVATE SLTWIN_EXE="$<TARGET_FILE:sltwin>")
  add_dependencies(test_studies sltwin)
  set_tests_properties(test_studies PROPERTIES FIXTURES_SETUP study_reports)
  # Each report in a real browser (headless Chromium): every image decodes, no console
  # messages, a screenshot saved next to it.
  add_test(NAME study_reports_in_browser
    COMMAND sh ${CMAKE_CURRENT_SOURCE_DIR}/browser_check.sh
      ${CMAKE_CURRENT_BINARY_DIR}/tmp/studies/precision ${CMAKE_CURRENT_BINARY_DIR}/tmp/studies/motion
      ${CMAKE_CURRENT_BINARY_DIR}/tmp/studies/materials ${CMAKE_CURRENT_BINARY_DIR}/tmp/studies/trajectory
      ${CMAKE_CURRENT_BINARY_DIR}/tmp/studies/mockup ${CMAKE_CURRENT_BINARY_DIR}/tmp/studies/patterns
      ${CMAKE_CURRENT_BINARY_DIR}/tmp/studies/sweep ${CMAKE_CURRENT_BINARY_DIR}/tmp/studies/fidelity)
  set_tests_properties(study_reports_in_browser PROPERTIES LABELS integration FIXTURES_REQUIRED study_reports)
  # Studies and datasets through a loopback Slurm cluster (needs root; skipped otherwise).
  add_test(NAME slurm_executor
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/slurm_check.sh $<TARGET_FILE:sltwin> ${PROJECT_SOURCE_DIR}
      ${CMAKE_CURRENT_BINARY_DIR}/tmp/slurm)
  set_tests_properties(slurm_executor PROPERTIES LABELS integration SKIP_RETURN_CODE 77 TIMEOUT 1500)
  # The determinism matrix (1 and 2 threads, a rerun, another seed) for render, reconstruct,
  # localize and a study, and kill-safety (SIGINT and SIGKILL) of render, study and dataset.
  add_test(NAME determinism_matrix
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/determinism_check.sh $<TARGET_FILE:sltwin> ${PROJECT_SOURCE_DIR}
      ${CMAKE_CURRENT_BINARY_DIR}/tmp/determinism)
  set_tests_properties(determinism_matrix PROPERTIES LABELS integration TIMEOUT 900)
  add_test(NAME kill_safety
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/kill_check.sh $<TARGET_FILE:sltwin> ${PROJECT_SOURCE_DIR}
      ${CMAKE_CURRENT_BINARY_DIR}/tmp/kill)
  set_tests_properties(kill_safety PROPERTIES LABELS integration TIMEOUT 900)
endif()

# The per-ISA kernel objects must export only their suffixed entry points: a weak (inline or
# template) symbol could be merged by the linker with another ISA's copy and run AVX-512 code on
# a CPU without it.
add_test(NAME kernel_symbols_isolated
  COMMAND sh ${CMAKE_CURRENT_SOURCE_DIR}/check_kernel_symbols.sh $<TARGET_OBJECTS:sltwin_recon_kernels>
  COMMAND_EXPAND_LISTS)
set_property(TEST kernel_symbols_isolated PROPERTY LABELS unit)
