add_executable(make_target_levels make_target_levels.cpp)
target_link_libraries(make_target_levels PRIVATE OpenVDB::openvdb)

add_executable(refine_box refine_box.cpp)
target_link_libraries(refine_box PRIVATE hexrefine_io)

add_executable(make_volumes make_volumes.cpp)
target_link_libraries(make_volumes PRIVATE OpenVDB::openvdb)
