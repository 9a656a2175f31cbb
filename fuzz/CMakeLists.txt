# libFuzzer targets for every reader that takes a user's file, and the command line.
# Built only with -DHEXREFINE_FUZZ=ON and clang (see the README's "Fuzzing"). Every
# fuzz/fuzz_NAME.cpp is a target; its saved corpus is fuzz/corpus/fuzz_NAME. Each gets a
# short ctest run over that corpus; fuzz/run_long.sh is the long run.
set(HEXREFINE_FUZZ_SECONDS 5 CACHE STRING "seconds of each target's short fuzzing run under ctest")

file(GLOB fuzz_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/fuzz_*.cpp)
foreach(src ${fuzz_sources})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE hexrefine_io)
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR})
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  add_test(NAME ${name}
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/run_short.sh $<TARGET_FILE:${name}>
                   ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${name} ${HEXREFINE_FUZZ_SECONDS})
  set_tests_properties(${name} PROPERTIES LABELS fuzz TIMEOUT 300)
endforeach()
