# 6DOF localization of known objects (DESIGN.md: pose → core, mesh; never sim).
find_package(nanoflann REQUIRED)
add_library(sltwin_pose src/model.cpp src/icp.cpp src/track.cpp)
add_library(sltwin::pose ALIAS sltwin_pose)
target_include_directories(sltwin_pose PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(sltwin_pose PUBLIC sltwin::core sltwin::mesh Eigen3::Eigen
  PRIVATE TBB::tbb nanoflann::nanoflann)
sltwin_target_defaults(sltwin_pose)
add_subdirectory(pcl)
