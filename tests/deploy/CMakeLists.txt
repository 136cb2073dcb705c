# The container's runtime package list against the built binaries.
add_test(NAME runtime_packages_test
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/runtime_packages_test.sh ${PROJECT_SOURCE_DIR}
                 $<TARGET_FILE:aloftd> $<TARGET_FILE:aloft>)
