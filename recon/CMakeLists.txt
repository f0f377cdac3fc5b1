add_library(sltwin_recon src/recon.cpp)
add_library(sltwin::recon ALIAS sltwin_recon)
target_include_directories(sltwin_recon PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(sltwin_recon PUBLIC sltwin::core sltwin::calib
  PRIVATE TBB::tbb opencv_core opencv_imgproc opencv_calib3d)
sltwin_target_defaults(sltwin_recon)
