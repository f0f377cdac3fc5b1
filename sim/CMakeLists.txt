add_library(sltwin_sim src/ray_scene.cpp src/render.cpp src/spectral.cpp src/speckle.cpp)
add_library(sltwin::sim ALIAS sltwin_sim)
target_include_directories(sltwin_sim PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(sltwin_sim
  PUBLIC sltwin::core sltwin::calib sltwin::scenes sltwin::materials
  PRIVATE embree TBB::tbb opencv_core)
sltwin_target_defaults(sltwin_sim)
