find_package(GTest CONFIG REQUIRED)
include(GoogleTest)

function(hexrefine_test name)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE hexrefine_core GTest::gtest GTest::gtest_main)
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60)
endfunction()

hexrefine_test(test_templates test_templates.cpp)
hexrefine_test(test_reference test_reference.cpp)
hexrefine_test(test_refiner test_refiner.cpp)
hexrefine_test(test_random test_random.cpp)
hexrefine_test(test_decomposition test_decomposition.cpp)
target_link_libraries(test_decomposition PRIVATE hexrefine_dist)
hexrefine_test(test_ghost_depth test_ghost_depth.cpp)
target_link_libraries(test_ghost_depth PRIVATE hexrefine_dist)
hexrefine_test(test_volume_share test_volume_share.cpp)
target_link_libraries(test_volume_share PRIVATE hexrefine_dist)
hexrefine_test(test_ordered_gather test_ordered_gather.cpp)
target_link_libraries(test_ordered_gather PRIVATE hexrefine_dist)
hexrefine_test(test_distributed test_distributed.cpp)
target_link_libraries(test_distributed PRIVATE hexrefine_dist hexrefine_io)

# Tests that drive the real hexrefine binary (tests/cli_fixture.h).
function(hexrefine_cli_test name)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE OpenVDB::openvdb GTest::gtest GTest::gtest_main)
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR})
  target_compile_definitions(${name} PRIVATE HEXREFINE_BIN="$<TARGET_FILE:hexrefine>"
                                             HEXREFINE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  add_dependencies(${name} hexrefine)
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60)
endfunction()

hexrefine_cli_test(test_cli test_cli.cpp)
hexrefine_cli_test(test_cli_check test_cli_check.cpp)
hexrefine_cli_test(test_cli_vdb test_cli_vdb.cpp)
hexrefine_cli_test(test_cli_surface test_cli_surface.cpp)
hexrefine_cli_test(test_mpi test_mpi.cpp)
hexrefine_test(test_shapes test_shapes.cpp)
hexrefine_test(test_three_template test_three_template.cpp)
hexrefine_test(test_determinism test_determinism.cpp)
hexrefine_test(test_marking test_marking.cpp)
hexrefine_test(test_validate test_validate.cpp)

add_executable(test_io test_io.cpp)
target_link_libraries(test_io PRIVATE hexrefine_io ZLIB::ZLIB GTest::gtest GTest::gtest_main)
target_compile_definitions(test_io PRIVATE HEXREFINE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
gtest_discover_tests(test_io DISCOVERY_TIMEOUT 60)
hexrefine_test(test_criteria test_criteria.cpp)

# Read back through the Exodus library itself.
add_executable(test_exodus test_exodus.cpp)
target_include_directories(test_exodus PRIVATE ${EXODUS_INCLUDE_DIR})
target_link_libraries(test_exodus PRIVATE hexrefine_io ${EXODUS_LIBRARY} netCDF::netcdf GTest::gtest GTest::gtest_main)
gtest_discover_tests(test_exodus DISCOVERY_TIMEOUT 60)

add_executable(test_vdb_read test_vdb_read.cpp)
target_link_libraries(test_vdb_read PRIVATE hexrefine_io GTest::gtest GTest::gtest_main)
gtest_discover_tests(test_vdb_read DISCOVERY_TIMEOUT 60)

add_executable(test_surface test_surface.cpp)
target_link_libraries(test_surface PRIVATE hexrefine_io GTest::gtest GTest::gtest_main)
gtest_discover_tests(test_surface DISCOVERY_TIMEOUT 60)

# Every output format read back by a tool that is not ours.
add_test(NAME IndependentReaders
         COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/readers/check_outputs.py
                 $<TARGET_FILE:hexrefine> ${PROJECT_SOURCE_DIR} ${CMAKE_CURRENT_BINARY_DIR}/readers)
hexrefine_test(test_surface_level_set test_surface_level_set.cpp)
target_link_libraries(test_surface_level_set PRIVATE hexrefine_io hexrefine_dist)
target_compile_definitions(test_surface_level_set PRIVATE HEXREFINE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
