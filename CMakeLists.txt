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
option(HEXREFINE_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer (use with Debug)" OFF)
option(HEXREFINE_FUZZ "Build the libFuzzer targets (clang only; implies the sanitizers)" OFF)
option(HEXREFINE_ODR_CHECK "Add target odr_check: every source linked once with GCC's link-time ODR check" OFF)

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
endif()
if(HEXREFINE_FUZZ AND NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  message(FATAL_ERROR "HEXREFINE_FUZZ needs clang (libFuzzer): -DCMAKE_CXX_COMPILER=clang++-14")
endif()
if(HEXREFINE_SANITIZE OR HEXREFINE_FUZZ)
  # Any undefined behaviour stops the run (a test then fails) instead of printing and going on.
  set(HEXREFINE_SANITIZER_FLAGS -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer)
  add_compile_options(${HEXREFINE_SANITIZER_FLAGS})
  add_link_options(${HEXREFINE_SANITIZER_FLAGS})
  # oneTBB's concurrent_hash_map casts a bucket marker to a pointer (see the list's comment).
  if(CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    # Named relative to the compiler's working directory (each directory's build folder
    # holds a copy), so the command line is the same in any clone and a compiler cache
    # can hit; the list's checksum as a definition makes a changed list a new command.
    foreach(dir . tests fuzz examples bench)
      configure_file(cmake/ubsan_ignorelist.txt ${CMAKE_BINARY_DIR}/${dir}/ubsan_ignorelist.txt COPYONLY)
    endforeach()
    file(MD5 ${PROJECT_SOURCE_DIR}/cmake/ubsan_ignorelist.txt ignorelist_md5)
    add_compile_options(-fsanitize-ignorelist=ubsan_ignorelist.txt)
    add_compile_definitions(HEXREFINE_UBSAN_IGNORELIST=${ignorelist_md5})
  else()
    add_compile_options(-fno-sanitize=alignment)
  endif()
  # -O1, as AddressSanitizer recommends: OpenVDB's accessors at -O0 made the suite an hour
  # long. Still a Debug build: assertions on, no NDEBUG. Tests run a twentieth of their
  # seeds (tests/test_scale.h).
  # Line tables are all the sanitizers' stack traces need, at a fraction of -g's
  # compile time and memory on OpenVDB's templates.
  if(CMAKE_BUILD_TYPE STREQUAL "Debug")
    add_compile_options(-O1 $<IF:$<CXX_COMPILER_ID:Clang>,-gline-tables-only,-g1>)
  endif()
  add_compile_definitions(HEXREFINE_TEST_DIVISOR=20 HEXREFINE_SANITIZED=1)
endif()
if(HEXREFINE_FUZZ)
  add_compile_options(-fsanitize=fuzzer-no-link)
endif()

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
  core/cell_quality.cpp
  core/validate.cpp
  core/reference_refiner.cpp
  core/patterns.cpp
  core/regions.cpp
  core/marking.cpp
  core/refiner.cpp
  core/partition.cpp
  core/limits.cpp
  core/targets.cpp
  core/face_table.cpp
  core/fe_model.cpp
  core/surface_check.cpp
  core/level_set.cpp
  core/surface_level_set.cpp
  core/criteria.cpp
  core/slice.cpp
)
target_include_directories(hexrefine_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(hexrefine_core PUBLIC TBB::tbb OpenVDB::openvdb Threads::Threads)

# --- dist: the distributed stages (domain decomposition; MPI lands here) ---------------
add_library(hexrefine_dist STATIC
  dist/decomposition.cpp
  dist/join.cpp
  dist/ordered_gather.cpp
  dist/joined_model.cpp
  dist/piece.cpp
  dist/fe_piece.cpp
  dist/cut_faces.cpp
  dist/validate_parts.cpp
  dist/volume_share.cpp
  dist/slab_fetch.cpp
  dist/thread_comm.cpp
  dist/mpi_comm.cpp
)
target_link_libraries(hexrefine_dist PUBLIC hexrefine_core PRIVATE MPI::MPI_CXX)

# --- io: file formats and run reports ------------------------------------------------
add_library(hexrefine_io STATIC
  io/atomic_file.cpp
  io/huge_page_malloc.cpp
  io/vtu.cpp
  io/vdb_io.cpp
  io/vdb_check.cpp
  io/report.cpp
  io/surface_mesh.cpp
  io/exodus_writer.cpp
  io/gmsh_writer.cpp
  io/abaqus_writer.cpp
  io/slice_image.cpp
  io/pipeline.cpp
  io/job_stages.cpp
  io/job_checks.cpp
  io/job_input.cpp
  io/job_criteria.cpp
  io/job_partition.cpp
  io/job_together.cpp
  io/job_pieces.cpp
  io/cli_args.cpp
  io/check_mesh.cpp
)
target_link_libraries(hexrefine_io PUBLIC hexrefine_core hexrefine_dist)
# Exodus 6.02 (Debian libexodusii-dev) has no CMake config: found by hand.
find_path(EXODUS_INCLUDE_DIR exodusII.h REQUIRED)
find_library(EXODUS_LIBRARY exoIIv2c REQUIRED)
find_package(netCDF CONFIG REQUIRED)
find_package(ZLIB REQUIRED)
# Blosc directly, to check a .vdb's compressed chunks before OpenVDB decodes them (io/vdb_check).
find_path(BLOSC_INCLUDE_DIR blosc.h REQUIRED)
find_library(BLOSC_LIBRARY blosc REQUIRED)
# HDF5 (under netCDF-4) directly, for one call: see io/exodus_writer.cpp.
find_path(HDF5_C_INCLUDE_DIR H5public.h PATHS /usr/include/hdf5/serial REQUIRED)
find_library(HDF5_C_LIBRARY NAMES hdf5_serial hdf5 REQUIRED)
target_include_directories(hexrefine_io PRIVATE ${EXODUS_INCLUDE_DIR} ${HDF5_C_INCLUDE_DIR} ${BLOSC_INCLUDE_DIR})
target_link_libraries(hexrefine_io PRIVATE ${EXODUS_LIBRARY} netCDF::netcdf ${HDF5_C_LIBRARY} OpenEXR::OpenEXR ZLIB::ZLIB
                      ${BLOSC_LIBRARY})

# --- tools: the command line -----------------------------------------------------------
add_executable(hexrefine tools/hexrefine.cpp)
target_link_libraries(hexrefine PRIVATE hexrefine_io)

add_subdirectory(examples)

# One-definition-rule check: two different types (or inline functions) of one name in
# two files are undefined behaviour that a Release build may hide (it did: two
# hexrefine::NodeSet). GCC compares every type's definitions across the files at link
# time (-Wodr, with LTO); -O0 keeps it quick. Build only this target:
#   cmake -S . -B build-odr -DHEXREFINE_ODR_CHECK=ON && cmake --build build-odr --target odr_check
if(HEXREFINE_ODR_CHECK)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
    message(FATAL_ERROR "HEXREFINE_ODR_CHECK needs GCC (-Wodr at link time)")
  endif()
  # The library and the command line (the tests' own helpers live in anonymous namespaces;
  # compiling them again doubled CI's time for this check).
  get_target_property(core_sources hexrefine_core SOURCES)
  get_target_property(io_sources hexrefine_io SOURCES)
  get_target_property(dist_sources hexrefine_dist SOURCES)
  list(TRANSFORM core_sources PREPEND ${CMAKE_CURRENT_SOURCE_DIR}/)
  list(TRANSFORM io_sources PREPEND ${CMAKE_CURRENT_SOURCE_DIR}/)
  list(TRANSFORM dist_sources PREPEND ${CMAKE_CURRENT_SOURCE_DIR}/)
  add_executable(odr_check EXCLUDE_FROM_ALL ${core_sources} ${io_sources} ${dist_sources} tools/hexrefine.cpp)
  target_include_directories(odr_check PRIVATE ${CMAKE_CURRENT_SOURCE_DIR} ${EXODUS_INCLUDE_DIR} ${HDF5_C_INCLUDE_DIR}
                             ${BLOSC_INCLUDE_DIR})
  target_compile_options(odr_check PRIVATE -O0 -flto -fno-fat-lto-objects)
  target_link_options(odr_check PRIVATE -O0 -flto -Werror=odr -Werror=lto-type-mismatch)
  target_link_libraries(odr_check PRIVATE TBB::tbb OpenVDB::openvdb Threads::Threads ${EXODUS_LIBRARY}
                        netCDF::netcdf ${HDF5_C_LIBRARY} OpenEXR::OpenEXR ZLIB::ZLIB ${BLOSC_LIBRARY} MPI::MPI_CXX)
endif()
if(HEXREFINE_BENCH)
  add_subdirectory(bench)
endif()

if(HEXREFINE_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(HEXREFINE_FUZZ)
  enable_testing()
  add_subdirectory(fuzz)
endif()
