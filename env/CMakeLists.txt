# env/: the BabyAI gridworld. Knows nothing of tensors or gRPC.
file(GLOB env_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cc)
if(NOT env_sources)
  return()  # nothing built yet
endif()
vlmhrl_library(NAME vlmhrl_env SOURCES ${env_sources}
               DEPS vlmhrl_base nlohmann_json::nlohmann_json
               PRIVATE_DEPS OpenCV::core OpenCV::imgproc OpenCV::videoio GIF::GIF)

# vlmhrl-env: one binary, one file per subcommand under tools/.
file(GLOB env_tool_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/tools/*.cc)
if(env_tool_sources)
  vlmhrl_executable(NAME vlmhrl-env SOURCES ${env_tool_sources} DEPS vlmhrl_env CLI11::CLI11)
endif()
