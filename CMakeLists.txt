cmake_minimum_required(VERSION 3.20)
project(sltwin VERSION 0.1.0 LANGUAGES CXX)

option(SLTWIN_WITH_SIM "Build the Embree simulator (sim) and the commands that render" ON)
option(SLTWIN_BUILD_TESTS "Build the Catch2 test suite" ON)
option(SLTWIN_SANITIZE "Instrument every target with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(SLTWIN_FUZZ "Build the libFuzzer targets of tests/fuzz (clang only; coverage on the input parsers)" OFF)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "" FORCE)
endif()
find_program(SLTWIN_CCACHE ccache)
if(SLTWIN_CCACHE)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${SLTWIN_CCACHE})
endif()

# Sanitizers and fuzzing apply to the whole tree, so a bug in any module is caught where it
# happens, not only in the harness. Every UB report aborts: none is recovered from.
if(SLTWIN_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer
                      -gline-tables-only)
  add_link_options(-fsanitize=address,undefined)
endif()
if(SLTWIN_FUZZ AND NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "SLTWIN_FUZZ needs clang (libFuzzer): configure with -DCMAKE_CXX_COMPILER=clang++")
endif()

find_package(Eigen3 REQUIRED NO_MODULE)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs calib3d)
find_package(OpenEXR REQUIRED)
find_package(yaml-cpp REQUIRED)
find_package(nlohmann_json REQUIRED)
find_package(TBB REQUIRED)
find_package(CLI11 REQUIRED)
find_package(TinyGLTF REQUIRED)
if(SLTWIN_WITH_SIM)
  find_package(embree 3 REQUIRED)
endif()

# One place for warnings; applied to every target of the project.
function(sltwin_target_defaults tgt)
  target_compile_options(${tgt} PRIVATE -Wall -Wextra -Wpedantic -Wshadow -Wno-unused-parameter)
endfunction()

# Source directory of the project, so tools can find calib/, scenes/, materials/ data
# when run from the build tree.
set(SLTWIN_DATA_DIR ${CMAKE_CURRENT_SOURCE_DIR})

add_subdirectory(core)
add_subdirectory(calib)
add_subdirectory(mesh)
add_subdirectory(materials)
add_subdirectory(scenes)
add_subdirectory(recon)
add_subdirectory(eval)
add_subdirectory(live)
if(SLTWIN_WITH_SIM)
  add_subdirectory(sim)
endif()
add_subdirectory(app)

if(SLTWIN_BUILD_TESTS)
  find_package(Catch2 REQUIRED)
  enable_testing()
  add_subdirectory(tests)
endif()
if(SLTWIN_FUZZ)
  # Coverage guidance where input is parsed and checked; the numeric kernels stay without it
  # (comparison tracing would slow the sanitizer unit suite many times over).
  foreach(dir_src core:yaml core:io core:stack core:limits core:trajectory core:transform scenes:scene
                  calib:rig calib:stereo calib:projector calib:board materials:material mesh:gltf)
    string(REPLACE ":" ";" ds ${dir_src})
    list(GET ds 0 d)
    list(GET ds 1 f)
    set_source_files_properties(${d}/src/${f}.cpp DIRECTORY ${d} PROPERTIES COMPILE_OPTIONS -fsanitize=fuzzer-no-link)
  endforeach()
  add_subdirectory(tests/fuzz)
endif()
