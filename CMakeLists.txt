cmake_minimum_required(VERSION 3.22)
project(valet VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

option(VALET_WERROR "Treat warnings as errors" OFF)
option(VALET_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(VALET_FUZZ "Build libFuzzer targets (needs clang)" OFF)
option(VALET_BENCH "Build Google Benchmark targets" ON)

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
endif()

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs calib3d features2d video)
find_package(yaml-cpp REQUIRED)
find_package(fmt REQUIRED)
find_package(spdlog REQUIRED)
find_package(CLI11 REQUIRED)
find_package(nlohmann_json REQUIRED)
find_package(Ceres REQUIRED)
find_package(Threads REQUIRED)
find_package(GTest REQUIRED)
if(VALET_BENCH)
  find_package(benchmark REQUIRED)
endif()

set(VALET_WARNINGS -Wall -Wextra -Wpedantic -Wno-deprecated-enum-enum-conversion)
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  list(APPEND VALET_WARNINGS -Wshadow=local)  # GCC's spelling; clang (the fuzz build) has none
endif()
if(VALET_WERROR)
  list(APPEND VALET_WARNINGS -Werror)
endif()
if(VALET_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
  if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
    # GCC 12's flow analysis under ASan flags libstdc++'s own <regex> and <functional> internals.
    list(APPEND VALET_WARNINGS -Wno-maybe-uninitialized)
  endif()
endif()

if(VALET_FUZZ)
  # Coverage instrumentation for every library the fuzz targets link.
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-omit-frame-pointer)
endif()

# Where tests find the project's data and the read-only shared data beside the checkout.
set(VALET_SOURCE_DIR ${CMAKE_CURRENT_SOURCE_DIR})
get_filename_component(VALET_SHARED_DIR ${CMAKE_CURRENT_SOURCE_DIR}/../shared ABSOLUTE)

enable_testing()
include(GoogleTest)
include(cmake/valet.cmake)

include_directories(${CMAKE_CURRENT_SOURCE_DIR}/src)

# Modules, dependencies pointing one way (see docs/architecture.md).
foreach(module common geometry camera calib surround perception slam vehicle motion sim io mission)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/src/valet/${module}/CMakeLists.txt)
    add_subdirectory(src/valet/${module})
  endif()
endforeach()

add_subdirectory(apps/valet)
add_subdirectory(tests)
if(VALET_BENCH AND EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/bench/CMakeLists.txt)
  add_subdirectory(bench)
endif()
if(VALET_FUZZ)
  add_subdirectory(fuzz)
endif()
