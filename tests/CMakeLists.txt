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
