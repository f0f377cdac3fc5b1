add_library(sltwin_calib src/camera.cpp src/projector.cpp src/rig.cpp src/stereo.cpp src/board.cpp
  src/zhang.cpp src/compare.cpp src/pattern_search.cpp)
add_library(sltwin::calib ALIAS sltwin_calib)
target_include_directories(sltwin_calib PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(sltwin_calib PUBLIC sltwin::core PRIVATE opencv_core opencv_imgproc opencv_calib3d
  opencv_aruco TBB::tbb)
sltwin_target_defaults(sltwin_calib)
