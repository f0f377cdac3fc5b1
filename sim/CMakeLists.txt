add_library(sltwin_sim src/ray_scene.cpp src/render.cpp src/spectral.cpp src/speckle.cpp src/calib_targets.cpp src/expose.cpp src/theory.cpp)
add_library(sltwin::sim ALIAS sltwin_sim)
target_include_directories(sltwin_sim PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
# Single-precision FFTW for the speckle and OTF image-plane filters.
find_package(PkgConfig REQUIRED)
pkg_check_modules(FFTW3F REQUIRED IMPORTED_TARGET fftw3f)
target_link_libraries(sltwin_sim
  PUBLIC sltwin::core sltwin::calib sltwin::scenes sltwin::materials
  PRIVATE embree TBB::tbb opencv_core PkgConfig::FFTW3F)
sltwin_target_defaults(sltwin_sim)
# errno is never read: without it sqrt is one instruction and the phase loops vectorize.
target_compile_options(sltwin_sim PRIVATE -fno-math-errno)
# No fused multiply-adds in the renderer: its phase kernel is built for several instruction sets
# (picked at load time), and without contraction every one gives the same bits.
set_source_files_properties(src/render.cpp PROPERTIES COMPILE_OPTIONS "-ffp-contract=off")
