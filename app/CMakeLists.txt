set(SLTWIN_APP_SOURCES main.cpp signals.cpp bench.cpp bench_icp.cpp calibrate.cpp localize.cpp track.cpp live.cpp)
if(SLTWIN_WITH_SIM)
  list(APPEND SLTWIN_APP_SOURCES study.cpp study_precision.cpp study_motion.cpp study_materials.cpp study_trajectory.cpp study_mockup.cpp study_sweep.cpp
    study_patterns.cpp dataset.cpp fidelity.cpp executor.cpp)
endif()
add_executable(sltwin ${SLTWIN_APP_SOURCES})
# The commit the build comes from: part of every study point's cache key.
execute_process(COMMAND git rev-parse --short=12 HEAD WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}
                OUTPUT_VARIABLE SLTWIN_BUILD_ID OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
if(NOT SLTWIN_BUILD_ID)
  set(SLTWIN_BUILD_ID "unknown")
endif()
target_compile_definitions(sltwin PRIVATE SLTWIN_PROJECT_VERSION="${PROJECT_VERSION}" SLTWIN_BUILD_ID="${SLTWIN_BUILD_ID}")
target_link_libraries(sltwin PRIVATE sltwin::core sltwin::calib sltwin::recon sltwin::eval sltwin::pose sltwin::pose_pcl sltwin::mesh sltwin::live CLI11::CLI11 TBB::tbb)
if(SLTWIN_WITH_SIM)
  target_link_libraries(sltwin PRIVATE sltwin::sim sltwin::scenes)
  target_compile_definitions(sltwin PRIVATE SLTWIN_HAVE_SIM=1)
endif()
sltwin_target_defaults(sltwin)
