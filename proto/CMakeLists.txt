# proto/: the wire contract, package vlmhrl.v1, built into vlmhrl_proto.
set(VLMHRL_PROTO_FILES ${CMAKE_CURRENT_SOURCE_DIR}/vlmhrl/v1/subgoal.proto)
set(VLMHRL_PROTO_OUT ${CMAKE_CURRENT_BINARY_DIR}/gen)
file(MAKE_DIRECTORY ${VLMHRL_PROTO_OUT})

# With the generated code, the contract's code and state names (include/vlmhrl/wire/).
add_library(vlmhrl_proto STATIC ${VLMHRL_PROTO_FILES} ${CMAKE_CURRENT_SOURCE_DIR}/src/names.cc)
target_link_libraries(vlmhrl_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)
target_include_directories(vlmhrl_proto PUBLIC ${VLMHRL_PROTO_OUT}
                           ${CMAKE_CURRENT_SOURCE_DIR}/include)
set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/src/names.cc PROPERTIES
                            COMPILE_OPTIONS "${VLMHRL_WARNINGS}")
protobuf_generate(TARGET vlmhrl_proto LANGUAGE cpp
                  IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR}
                  PROTOC_OUT_DIR ${VLMHRL_PROTO_OUT})
protobuf_generate(TARGET vlmhrl_proto LANGUAGE grpc
                  GENERATE_EXTENSIONS .grpc.pb.h .grpc.pb.cc
                  PLUGIN protoc-gen-grpc=$<TARGET_FILE:gRPC::grpc_cpp_plugin>
                  IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR}
                  PROTOC_OUT_DIR ${VLMHRL_PROTO_OUT})

# The descriptor set with comments, read by the test that every element is documented.
set(VLMHRL_PROTO_DESCRIPTOR ${CMAKE_CURRENT_BINARY_DIR}/vlmhrl_v1.desc CACHE INTERNAL "")
add_custom_command(
  OUTPUT ${VLMHRL_PROTO_DESCRIPTOR}
  COMMAND protobuf::protoc --include_source_info --include_imports
          --descriptor_set_out=${VLMHRL_PROTO_DESCRIPTOR}
          -I ${CMAKE_CURRENT_SOURCE_DIR} ${VLMHRL_PROTO_FILES}
  DEPENDS ${VLMHRL_PROTO_FILES}
  COMMENT "Writing the vlmhrl.v1 descriptor set")
add_custom_target(vlmhrl_proto_descriptor ALL DEPENDS ${VLMHRL_PROTO_DESCRIPTOR})
