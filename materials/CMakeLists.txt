add_library(sltwin_materials src/brdf.cpp src/material.cpp)
add_library(sltwin::materials ALIAS sltwin_materials)
# Vectorised clones (wave_sines) must give the bits of the baseline build: no FMA contraction.
set_source_files_properties(src/brdf.cpp PROPERTIES COMPILE_OPTIONS "-ffp-contract=off")
target_include_directories(sltwin_materials PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(sltwin_materials PUBLIC sltwin::core)
sltwin_target_defaults(sltwin_materials)
