# The container's runtime package list against the built binaries.
add_test(NAME runtime_packages_test
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/runtime_packages_test.sh ${PROJECT_SOURCE_DIR}
                 $<TARGET_FILE:aloftd> $<TARGET_FILE:aloft>)

# Session affinity through nginx in front of three aloftd (skipped without nginx).
aloft_add_test(affinity_test affinity_test.cc DEPS aloft::client TIMEOUT 120)
target_compile_definitions(affinity_test PRIVATE ALOFTD_PATH="$<TARGET_FILE:aloftd>"
                                                 ALOFT_CLI_PATH="$<TARGET_FILE:aloft>"
                                                 ALOFT_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(affinity_test aloftd aloft)

# The Kubernetes and compose manifests against what docs/deploy.md says.
add_test(NAME manifests_test COMMAND python3 ${CMAKE_CURRENT_SOURCE_DIR}/manifests_test.py ${PROJECT_SOURCE_DIR})
set_tests_properties(manifests_test PROPERTIES TIMEOUT 120)
