add_library(sltwin_core
  src/error.cpp src/limits.cpp src/yaml.cpp src/io.cpp src/input_file.cpp src/output.cpp src/progress.cpp src/stack.cpp src/transform.cpp src/trajectory.cpp)
add_library(sltwin::core ALIAS sltwin_core)
target_include_directories(sltwin_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(sltwin_core
  PUBLIC Eigen3::Eigen yaml-cpp nlohmann_json::nlohmann_json
  PRIVATE opencv_imgcodecs opencv_imgproc opencv_core OpenEXR::OpenEXR)
target_compile_definitions(sltwin_core PUBLIC SLTWIN_DATA_DIR="${SLTWIN_DATA_DIR}")
sltwin_target_defaults(sltwin_core)
