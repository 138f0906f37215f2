# agent/: the HRL loop shared by the server and the clients. Knows nothing of gRPC.
file(GLOB agent_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cc)
if(NOT agent_sources)
  return()
endif()
find_package(OpenSSL REQUIRED)
set(agent_deps vlmhrl_model vlmhrl_env)
if(TARGET vlmhrl_skills)
  list(APPEND agent_deps vlmhrl_skills)
endif()
vlmhrl_library(NAME vlmhrl_agent SOURCES ${agent_sources} DEPS ${agent_deps}
               PRIVATE_DEPS OpenCV::core OpenCV::imgproc OpenCV::imgcodecs OpenSSL::Crypto)
if(NOT TARGET vlmhrl_agent)
  return()
endif()
if(TARGET vlmhrl_skills)
  target_compile_definitions(vlmhrl_agent PUBLIC VLMHRL_HAVE_SKILLS=1)
endif()

vlmhrl_executable(NAME vlmhrl-train
                  SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/tools/train_main.cc
                          ${CMAKE_CURRENT_SOURCE_DIR}/tools/sweep.cc
                  DEPS vlmhrl_agent vlmhrl_process_group CLI11::CLI11)

# vlmhrl-model's `flamingo` subcommand reads histories in the wire contract's JSON form, which
# agent/ owns, so it joins the tool here; the model library itself stays independent of agent/.
if(TARGET vlmhrl-model)
  target_sources(vlmhrl-model PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/tools/flamingo_command.cc)
  target_include_directories(vlmhrl-model PRIVATE ${CMAKE_SOURCE_DIR}/model/tools)
  target_link_libraries(vlmhrl-model PRIVATE vlmhrl_agent)
  target_compile_definitions(vlmhrl-model PRIVATE VLMHRL_MODEL_FLAMINGO_COMMAND=1)
endif()
