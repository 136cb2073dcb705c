aloft_add_test(config_test config_test.cc DEPS aloft::server_core)
target_compile_definitions(config_test PRIVATE ALOFT_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
aloft_add_test(session_test session_test.cc DEPS aloft::server_core)
aloft_add_test(validate_test validate_test.cc DEPS aloft::server_core)
aloft_add_test(contract_test contract_test.cc DEPS aloft::server_core aloft::client aloft::map TIMEOUT 300)
aloft_add_test(call_contract_test call_contract_test.cc DEPS aloft::server_core aloft::client aloft::map
               TIMEOUT 300)
aloft_add_test(aloftd_process_test aloftd_process_test.cc DEPS aloft::client)
target_compile_definitions(aloftd_process_test PRIVATE ALOFTD_PATH="$<TARGET_FILE:aloftd>"
                                                      ALOFT_CLI_PATH="$<TARGET_FILE:aloft>")
add_dependencies(aloftd_process_test aloftd aloft)

aloft_add_test(api_doc_test api_doc_test.cc DEPS aloft::proto)
target_compile_definitions(api_doc_test PRIVATE API_DOC_PATH="${PROJECT_SOURCE_DIR}/docs/api.md")
aloft_add_test(map_growth_test map_growth_test.cc DEPS aloft::server_core aloft::map TIMEOUT 300)

# TLS (a throwaway PKI from scripts/make-test-pki.sh), bearer tokens, tenant
# isolation over every RPC, SIGHUP reload on the binary.
aloft_add_test(security_test security_test.cc DEPS aloft::server_core aloft::client aloft::map TIMEOUT 300)
target_compile_definitions(security_test PRIVATE ALOFT_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                                                 ALOFTD_PATH="$<TARGET_FILE:aloftd>")
add_dependencies(security_test aloftd)

# SIGKILL at chosen and random moments, restart on the same SQLite store.
aloft_add_test(durability_test durability_test.cc DEPS aloft::server_core aloft::client aloft::map TIMEOUT 300)
target_compile_definitions(durability_test PRIVATE ALOFTD_PATH="$<TARGET_FILE:aloftd>")
add_dependencies(durability_test aloftd)

# A real redis-server on a free port; two aloftd replicas sharing it.
aloft_add_test(redis_store_test redis_store_test.cc DEPS aloft::server_core aloft::client aloft::map TIMEOUT 300)
target_compile_definitions(redis_store_test PRIVATE ALOFTD_PATH="$<TARGET_FILE:aloftd>")
add_dependencies(redis_store_test aloftd)
