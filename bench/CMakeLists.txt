add_executable(bench_refine bench_refine.cpp)
target_link_libraries(bench_refine PRIVATE hexrefine_io)

add_executable(bench_bunny bench_bunny.cpp)
target_link_libraries(bench_bunny PRIVATE hexrefine_io)
target_compile_definitions(bench_bunny PRIVATE HEXREFINE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

add_executable(warm_memory warm_memory.cpp)
