# libFuzzer targets (SLTWIN_FUZZ=ON, clang): one per loader that reads user files. Run them
# with scripts/fuzz, which seeds each from the bad-input corpus and the shipped files.
function(sltwin_fuzz name)
  add_executable(${name} ${name}.cpp)
  target_link_libraries(${name} PRIVATE ${ARGN})
  target_compile_options(${name} PRIVATE -fsanitize=fuzzer)
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  sltwin_target_defaults(${name})
endfunction()

sltwin_fuzz(fuzz_scene sltwin::scenes)
sltwin_fuzz(fuzz_calibration sltwin::calib)
sltwin_fuzz(fuzz_gltf sltwin::mesh)
sltwin_fuzz(fuzz_stack sltwin::core)
