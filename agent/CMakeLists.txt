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
                  DEPS vlmhrl_agent CLI11::CLI11)
