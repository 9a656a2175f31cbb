cmake_minimum_required(VERSION 3.20)
project(hexrefine VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
option(HEXREFINE_TESTS "Build the test suite" ON)
option(HEXREFINE_BENCH "Build the benchmarks" ON)

# Debian 12's OpenVDB 10 ships find modules, not a package config.
list(APPEND CMAKE_MODULE_PATH /usr/lib/x86_64-linux-gnu/cmake/OpenVDB)
find_package(TBB CONFIG REQUIRED)
find_package(OpenVDB REQUIRED)
find_package(MPI REQUIRED COMPONENTS CXX)
find_package(OpenEXR CONFIG REQUIRED)
find_package(Imath CONFIG REQUIRED)
find_package(Threads REQUIRED)

add_compile_options(-Wall -Wextra -Wno-unused-parameter)

# --- core: the algorithm, no file I/O -------------------------------------------
add_library(hexrefine_core STATIC
  core/templates.cpp
  core/quality.cpp
  core/validate.cpp
  core/reference_refiner.cpp
  core/patterns.cpp
  core/regions.cpp
  core/marking.cpp
  core/refiner.cpp
  core/limits.cpp
  core/targets.cpp
  core/face_table.cpp
  core/fe_model.cpp
)
target_include_directories(hexrefine_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(hexrefine_core PUBLIC TBB::tbb OpenVDB::openvdb Threads::Threads)

# --- io: file formats and run reports ------------------------------------------------
add_library(hexrefine_io STATIC
  io/atomic_file.cpp
  io/vtu.cpp
  io/vdb_io.cpp
  io/report.cpp
)
target_link_libraries(hexrefine_io PUBLIC hexrefine_core)

# --- tools: the command line -----------------------------------------------------------
add_executable(hexrefine tools/hexrefine.cpp)
target_link_libraries(hexrefine PRIVATE hexrefine_io)

add_subdirectory(examples)
if(HEXREFINE_BENCH)
  add_subdirectory(bench)
endif()

if(HEXREFINE_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
