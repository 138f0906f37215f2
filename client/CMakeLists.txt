# client/: the gRPC client wrapper and CLI (vlmhrl_client) and the `vlmhrl` binary.
file(GLOB client_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cc
     ${CMAKE_CURRENT_SOURCE_DIR}/src/cli/*.cc)
vlmhrl_library(NAME vlmhrl_client SOURCES ${client_sources}
               DEPS vlmhrl_proto gRPC::grpc++ protobuf::libprotobuf Threads::Threads
               PRIVATE_DEPS CLI11::CLI11)

# grpc.health.v1, whose .proto and C++ client Debian's gRPC packages do not ship.
set(health_out ${CMAKE_CURRENT_BINARY_DIR}/gen)
file(MAKE_DIRECTORY ${health_out})
target_sources(vlmhrl_client PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/grpc/health/v1/health.proto)
target_include_directories(vlmhrl_client PRIVATE ${health_out})
protobuf_generate(TARGET vlmhrl_client LANGUAGE cpp
                  IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR} PROTOC_OUT_DIR ${health_out})
protobuf_generate(TARGET vlmhrl_client LANGUAGE grpc
                  GENERATE_EXTENSIONS .grpc.pb.h .grpc.pb.cc
                  PLUGIN protoc-gen-grpc=$<TARGET_FILE:gRPC::grpc_cpp_plugin>
                  IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR} PROTOC_OUT_DIR ${health_out})

vlmhrl_executable(NAME vlmhrl SOURCES tools/vlmhrl.cc DEPS vlmhrl_client)
# `propose --level` builds a level's first observation with the environment (through agent/).
if(TARGET vlmhrl_agent)
  target_link_libraries(vlmhrl PRIVATE vlmhrl_agent)
  target_compile_definitions(vlmhrl PRIVATE VLMHRL_CLI_LEVELS=1)
endif()

# vlmhrl-agent: simulated BabyAI agents against a server. It needs agent/ for the environment
# and the oracle skills (env/ reached through agent/env_api.h); it uses no model internals.
if(TARGET vlmhrl_agent)
  add_subdirectory(robot)
  vlmhrl_executable(NAME vlmhrl-agent SOURCES tools/agent/main.cc tools/agent/episode.cc
                    DEPS vlmhrl_robot CLI11::CLI11)
endif()

# The example robots of docs/robots.md, written against the wire contract and gRPC alone.
vlmhrl_executable(NAME vlmhrl-example-robot SOURCES examples/parcel_robot.cc
                  DEPS vlmhrl_proto gRPC::grpc++)
