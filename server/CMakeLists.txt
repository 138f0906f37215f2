# server/: the gRPC front door (vlmhrl_server) and its binary (vlmhrl-server).
file(GLOB server_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cc
     ${CMAKE_CURRENT_SOURCE_DIR}/src/*/*.cc)
vlmhrl_library(NAME vlmhrl_server SOURCES ${server_sources}
               DEPS vlmhrl_base vlmhrl_proto gRPC::grpc++ protobuf::libprotobuf Threads::Threads
               PRIVATE_DEPS gRPC::grpc++_reflection SQLite::SQLite3 spdlog::spdlog
                            nlohmann_json::nlohmann_json prometheus-cpp::pull
                            prometheus-cpp::core)

execute_process(COMMAND git rev-parse --short=12 HEAD
                WORKING_DIRECTORY ${CMAKE_SOURCE_DIR}
                OUTPUT_VARIABLE VLMHRL_SOURCE_REVISION OUTPUT_STRIP_TRAILING_WHITESPACE
                ERROR_QUIET)
if(NOT VLMHRL_SOURCE_REVISION AND NOT "$ENV{VLMHRL_REVISION}" STREQUAL "")
  string(SUBSTRING "$ENV{VLMHRL_REVISION}" 0 12 VLMHRL_SOURCE_REVISION)
endif()
if(NOT VLMHRL_SOURCE_REVISION)
  set(VLMHRL_SOURCE_REVISION unknown)
endif()
set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/src/server.cc PROPERTIES
  COMPILE_DEFINITIONS "VLMHRL_VERSION=\"${PROJECT_VERSION}\";VLMHRL_SOURCE_REVISION=\"${VLMHRL_SOURCE_REVISION}\"")

# server/app/: the glue that serves the Flamingo high-level policy (agent/, model/) through
# the generic server's seams and trains it in jobs. Built only when agent/ is.
set(server_app_deps)
if(TARGET vlmhrl_agent)
  file(GLOB server_app_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/app/src/*.cc)
  add_library(vlmhrl_server_app STATIC ${server_app_sources})
  target_include_directories(vlmhrl_server_app PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/app/include)
  target_link_libraries(vlmhrl_server_app PUBLIC vlmhrl_server vlmhrl_agent)
  target_compile_options(vlmhrl_server_app PRIVATE ${VLMHRL_WARNINGS})
  target_compile_definitions(vlmhrl_server_app PUBLIC VLMHRL_HAVE_SERVER_APP=1)
  set(server_app_deps vlmhrl_server_app)
endif()

vlmhrl_executable(NAME vlmhrl-server SOURCES tools/vlmhrl_server.cc
                  DEPS vlmhrl_server ${server_app_deps} spdlog::spdlog CLI11::CLI11)
