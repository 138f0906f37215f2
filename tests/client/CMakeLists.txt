if(NOT TARGET vlmhrl_client OR NOT TARGET vlmhrl_server)
  return()
endif()
# Every *_test.cc here is one GoogleTest binary linked against vlmhrl_client (and
# vlmhrl_server, which the tests run in-process).
file(GLOB test_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cc)
# Like vlmhrl_test, but each CTest name carries the binary's name (client_<stem>.Suite.Test)
# so `ctest -R 'client_'` selects exactly these tests.
foreach(source ${test_sources})
  get_filename_component(name ${source} NAME_WE)
  set(target client_${name})
  add_executable(${target} ${source})
  target_link_libraries(${target} PRIVATE vlmhrl_client vlmhrl_server GTest::gtest GTest::gtest_main)
  target_compile_options(${target} PRIVATE ${VLMHRL_WARNINGS})
  gtest_discover_tests(${target} TEST_PREFIX ${target}. DISCOVERY_TIMEOUT 120
                       PROPERTIES TIMEOUT 120 WORKING_DIRECTORY ${CMAKE_SOURCE_DIR})
endforeach()

# The restart integration test drives the real binaries.
if(TARGET client_agent_restart_test AND TARGET vlmhrl-agent AND TARGET vlmhrl-server)
  target_compile_definitions(client_agent_restart_test PRIVATE
                             VLMHRL_SERVER_BIN="$<TARGET_FILE:vlmhrl-server>"
                             VLMHRL_AGENT_BIN="$<TARGET_FILE:vlmhrl-agent>")
  add_dependencies(client_agent_restart_test vlmhrl-server vlmhrl-agent)
endif()
