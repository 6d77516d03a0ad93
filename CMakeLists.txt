cmake_minimum_required(VERSION 3.20)
project(vscan VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
add_compile_options(-Wall -Wextra)

option(VSCAN_BUILD_TESTS "Build the GoogleTest suites" ON)
option(VSCAN_BUILD_BENCHMARKS "Build the benchmark programs" ON)
option(VSCAN_SANITIZE "Build everything with AddressSanitizer + UndefinedBehaviorSanitizer (tools/sanitize.sh)" OFF)
option(VSCAN_FUZZ "Build the libFuzzer targets in tests/fuzz (clang; tools/fuzz.sh)" OFF)
if(VSCAN_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
  if(CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    # At -O1 with ASan clang does not vectorise the loops marked `vectorize(assume_safety)` and
    # says so; the pragma is for the optimised build.
    add_compile_options(-Wno-pass-failed)
    # Findings in dependencies' headers that are theirs to fix (tools/sanitize_ignorelist.txt).
    add_compile_options(-fsanitize-ignorelist=${CMAKE_SOURCE_DIR}/tools/sanitize_ignorelist.txt)
  endif()
endif()

# Debian's libopenvdb-dev ships FindOpenVDB.cmake in its multiarch cmake/OpenVDB folder.
file(GLOB _vscan_openvdb_module_dirs /usr/lib/*/cmake/OpenVDB /usr/local/lib/cmake/OpenVDB)
list(APPEND CMAKE_MODULE_PATH ${_vscan_openvdb_module_dirs})

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(TBB REQUIRED)
find_package(OpenVDB REQUIRED)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs)
find_package(embree 3 REQUIRED)
find_package(OpenMesh REQUIRED)
find_package(nlohmann_json REQUIRED)
find_package(CLI11 REQUIRED)
find_package(nanoflann REQUIRED)
find_package(Threads REQUIRED)

find_package(TinyGLTF REQUIRED)  # Debian ships it as a shared library: TinyGLTF::TinyGLTF

# Sources include modules by their folder name: #include "io/camera.hpp".
include_directories(${CMAKE_SOURCE_DIR})

add_subdirectory(io)
add_subdirectory(icp)
add_subdirectory(tsdf)
add_subdirectory(raycast)
add_subdirectory(datasets)
add_subdirectory(scanner)
add_subdirectory(trackers)
add_subdirectory(tools)

if(VSCAN_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(VSCAN_FUZZ)
  add_subdirectory(tests/fuzz)
endif()
