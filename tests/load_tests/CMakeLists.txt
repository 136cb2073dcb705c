aloft_add_test(histogram_test histogram_test.cc DEPS aloft::load)
aloft_add_test(scenario_test scenario_test.cc DEPS aloft::load)
target_compile_definitions(scenario_test PRIVATE ALOFT_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

# A short load run (about 40 s) of the real binaries on loopback.
aloft_add_test(load_process_test load_process_test.cc DEPS aloft::client TIMEOUT 240)
target_compile_definitions(load_process_test PRIVATE ALOFTD_PATH="$<TARGET_FILE:aloftd>"
                                                     ALOFT_LOAD_PATH="$<TARGET_FILE:aloft-load>"
                                                     ALOFT_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(load_process_test aloftd aloft-load)
