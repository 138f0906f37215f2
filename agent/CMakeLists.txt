# agent/: the HRL loop shared by the server and the clients. Knows nothing of gRPC.
file(GLOB agent_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cc)
if(NOT agent_sources)
  return()
endif()
vlmhrl_library(NAME vlmhrl_agent SOURCES ${agent_sources} DEPS vlmhrl_model)
