# The ZNCC row kernel is compiled once per instruction set; the choice is made at run time,
# so one binary runs on any x86-64 CPU without -march=native.
add_library(sltwin_recon_kernels OBJECT src/zncc_avx512.cpp src/zncc_avx2.cpp src/zncc_portable.cpp)
set_source_files_properties(src/zncc_avx512.cpp PROPERTIES COMPILE_OPTIONS "-mavx512f;-mavx512bw;-mavx512vl;-mfma;-ffp-contract=fast")
set_source_files_properties(src/zncc_avx2.cpp PROPERTIES COMPILE_OPTIONS "-mavx2;-mfma;-ffp-contract=fast")
set_source_files_properties(src/zncc_portable.cpp PROPERTIES COMPILE_OPTIONS "-ffp-contract=fast")
target_compile_options(sltwin_recon_kernels PRIVATE -O3)
sltwin_target_defaults(sltwin_recon_kernels)

add_library(sltwin_recon src/recon.cpp src/zncc_fast.cpp $<TARGET_OBJECTS:sltwin_recon_kernels>)
add_library(sltwin::recon ALIAS sltwin_recon)
target_include_directories(sltwin_recon PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(sltwin_recon PUBLIC sltwin::core sltwin::calib
  PRIVATE TBB::tbb opencv_core opencv_imgproc opencv_calib3d)
sltwin_target_defaults(sltwin_recon)
add_subdirectory(pose)
