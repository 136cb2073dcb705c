# Test-only client of the standard gRPC health service.
set(HEALTH_GEN ${CMAKE_CURRENT_BINARY_DIR}/gen)
file(MAKE_DIRECTORY ${HEALTH_GEN})
get_target_property(GRPC_CPP_PLUGIN gRPC::grpc_cpp_plugin LOCATION)
add_custom_command(
  OUTPUT ${HEALTH_GEN}/health.pb.cc ${HEALTH_GEN}/health.grpc.pb.cc
  COMMAND protobuf::protoc --proto_path=${CMAKE_CURRENT_SOURCE_DIR}
          --cpp_out=${HEALTH_GEN} --grpc_out=${HEALTH_GEN}
          --plugin=protoc-gen-grpc=${GRPC_CPP_PLUGIN} ${CMAKE_CURRENT_SOURCE_DIR}/health.proto
  DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/health.proto)
add_library(aloft_test_health ${HEALTH_GEN}/health.pb.cc ${HEALTH_GEN}/health.grpc.pb.cc)
target_include_directories(aloft_test_health PUBLIC ${HEALTH_GEN})
target_link_libraries(aloft_test_health PUBLIC protobuf::libprotobuf gRPC::grpc++)

aloft_add_test(config_test config_test.cc DEPS aloft::server_core)
target_compile_definitions(config_test PRIVATE ALOFT_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
aloft_add_test(session_test session_test.cc DEPS aloft::server_core)
aloft_add_test(contract_test contract_test.cc DEPS aloft::server_core aloft::client aloft::map aloft_test_health
               TIMEOUT 300)
aloft_add_test(call_contract_test call_contract_test.cc DEPS aloft::server_core aloft::client aloft::map
               aloft_test_health TIMEOUT 300)
aloft_add_test(aloftd_process_test aloftd_process_test.cc DEPS aloft::client)
target_compile_definitions(aloftd_process_test PRIVATE ALOFTD_PATH="$<TARGET_FILE:aloftd>")
add_dependencies(aloftd_process_test aloftd)

aloft_add_test(api_doc_test api_doc_test.cc DEPS aloft::proto)
target_compile_definitions(api_doc_test PRIVATE API_DOC_PATH="${PROJECT_SOURCE_DIR}/docs/api.md")
aloft_add_test(map_growth_test map_growth_test.cc DEPS aloft::server_core aloft::map TIMEOUT 300)
