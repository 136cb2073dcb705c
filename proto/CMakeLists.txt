# Generated C++ for the v1 API: target aloft::proto.
set(ALOFT_PROTO_SRC ${CMAKE_CURRENT_SOURCE_DIR}/aloft/v1/planner.proto)
set(GEN ${CMAKE_CURRENT_BINARY_DIR})
set(GEN_FILES ${GEN}/aloft/v1/planner.pb.cc ${GEN}/aloft/v1/planner.pb.h
              ${GEN}/aloft/v1/planner.grpc.pb.cc ${GEN}/aloft/v1/planner.grpc.pb.h)
get_target_property(GRPC_CPP_PLUGIN gRPC::grpc_cpp_plugin LOCATION)
add_custom_command(
  OUTPUT ${GEN_FILES}
  COMMAND protobuf::protoc
    --proto_path=${CMAKE_CURRENT_SOURCE_DIR}
    --cpp_out=${GEN} --grpc_out=${GEN}
    --plugin=protoc-gen-grpc=${GRPC_CPP_PLUGIN}
    ${ALOFT_PROTO_SRC}
  DEPENDS ${ALOFT_PROTO_SRC}
  COMMENT "protoc aloft/v1/planner.proto")
add_library(aloft_proto ${GEN_FILES})
add_library(aloft::proto ALIAS aloft_proto)
target_include_directories(aloft_proto PUBLIC ${GEN})
target_link_libraries(aloft_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)
