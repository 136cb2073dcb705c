# Generated C++ for the v1 API and the standard health protocol the server
# serves and the client calls: target aloft::proto.
set(GEN ${CMAKE_CURRENT_BINARY_DIR})
get_target_property(GRPC_CPP_PLUGIN gRPC::grpc_cpp_plugin LOCATION)
set(GEN_FILES)
foreach(proto aloft/v1/planner grpc/health/v1/health)
  set(out ${GEN}/${proto}.pb.cc ${GEN}/${proto}.pb.h ${GEN}/${proto}.grpc.pb.cc ${GEN}/${proto}.grpc.pb.h)
  add_custom_command(
    OUTPUT ${out}
    COMMAND protobuf::protoc
      --proto_path=${CMAKE_CURRENT_SOURCE_DIR}
      --cpp_out=${GEN} --grpc_out=${GEN}
      --plugin=protoc-gen-grpc=${GRPC_CPP_PLUGIN}
      ${CMAKE_CURRENT_SOURCE_DIR}/${proto}.proto
    DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${proto}.proto
    COMMENT "protoc ${proto}.proto")
  list(APPEND GEN_FILES ${out})
endforeach()
add_library(aloft_proto ${GEN_FILES})
add_library(aloft::proto ALIAS aloft_proto)
target_include_directories(aloft_proto PUBLIC ${GEN})
target_link_libraries(aloft_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)
