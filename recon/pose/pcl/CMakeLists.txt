# PCL's point-to-plane ICP as a baseline peer (tests, `sltwin bench icp`), confined to this one
# small target. Debian's PCLConfig.cmake drags VTK in (and VTK an MPI target that is not
# installed), so the four PCL libraries this file needs are found directly; nothing of PCL,
# FLANN or Boost is visible outside the target.
find_path(PCL_ICP_INCLUDE_DIR pcl/registration/icp.h PATH_SUFFIXES pcl-1.13 pcl-1.12 pcl-1.11 pcl-1.10 REQUIRED)
set(_pcl_libs)
foreach(_c registration search kdtree common)
  find_library(PCL_ICP_${_c}_LIBRARY NAMES pcl_${_c} REQUIRED)
  list(APPEND _pcl_libs ${PCL_ICP_${_c}_LIBRARY})
endforeach()
find_library(PCL_ICP_FLANN_LIBRARY NAMES flann_cpp REQUIRED)
find_package(Boost REQUIRED)

add_library(sltwin_pose_pcl src/pcl_icp.cpp)
add_library(sltwin::pose_pcl ALIAS sltwin_pose_pcl)
target_include_directories(sltwin_pose_pcl PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(sltwin_pose_pcl PUBLIC sltwin::pose sltwin::core Eigen3::Eigen)
target_include_directories(sltwin_pose_pcl SYSTEM PRIVATE ${PCL_ICP_INCLUDE_DIR} ${Boost_INCLUDE_DIRS})
target_link_libraries(sltwin_pose_pcl PRIVATE ${_pcl_libs} ${PCL_ICP_FLANN_LIBRARY})
sltwin_target_defaults(sltwin_pose_pcl)
target_compile_options(sltwin_pose_pcl PRIVATE -Wno-array-bounds)  # GCC 12 false positives inside PCL/Eigen templates
