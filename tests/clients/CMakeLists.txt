aloft_add_test(cloud_io_test cloud_io_test.cc DEPS aloft::client)
aloft_add_test(mavlink_test mavlink_test.cc DEPS aloft::bridge)
aloft_add_test(sensors_test sensors_test.cc DEPS aloft::bridge)
aloft_add_test(trajectory_server_test trajectory_server_test.cc DEPS aloft::bridge aloft::optimize)
aloft_add_test(sim_test sim_test.cc DEPS aloft::sim aloft::optimize)
aloft_add_test(sim_world_test sim_world_test.cc DEPS aloft::sim)
add_executable(mavlink_crosscheck_tool mavlink_crosscheck_tool.cc)
target_link_libraries(mavlink_crosscheck_tool PRIVATE aloft::bridge)
aloft_warnings(mavlink_crosscheck_tool)
add_test(NAME mavlink_crosscheck_test
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/mavlink_crosscheck_test.sh $<TARGET_FILE:mavlink_crosscheck_tool>
                 ${CMAKE_CURRENT_SOURCE_DIR}/node)
set_tests_properties(mavlink_crosscheck_test PROPERTIES TIMEOUT 120)
aloft_add_test(closed_loop_test closed_loop_test.cc DEPS aloft::sim aloft::server_core TIMEOUT 300)
