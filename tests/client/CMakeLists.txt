if(NOT TARGET vlmhrl_client OR NOT TARGET vlmhrl_server)
  return()
endif()
# Every *_test.cc here is one test binary client_<stem>, linked against vlmhrl_client and
# vlmhrl_server (the tests run a server in-process).
vlmhrl_module_tests(MODULE client DEPS vlmhrl_client vlmhrl_server TIMEOUT 120)

# The restart integration test drives the real binaries.
if(TARGET client_agent_restart_test AND TARGET vlmhrl-agent AND TARGET vlmhrl-server)
  target_compile_definitions(client_agent_restart_test PRIVATE
                             VLMHRL_SERVER_BIN="$<TARGET_FILE:vlmhrl-server>"
                             VLMHRL_AGENT_BIN="$<TARGET_FILE:vlmhrl-agent>")
  add_dependencies(client_agent_restart_test vlmhrl-server vlmhrl-agent)
  if(TARGET vlmhrl_skills)
    target_link_libraries(client_agent_restart_test PRIVATE vlmhrl_skills)
    target_compile_definitions(client_agent_restart_test PRIVATE VLMHRL_HAVE_SKILLS=1)
  endif()
endif()

# The README's "By hand" section, run as written against the real binaries (port 50051).
if(TARGET vlmhrl-server AND TARGET vlmhrl)
  add_test(NAME client_readme_by_hand
           COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/readme_by_hand_test.sh ${CMAKE_SOURCE_DIR}
                   ${CMAKE_BINARY_DIR})
  set_tests_properties(client_readme_by_hand PROPERTIES TIMEOUT 240 RESOURCE_LOCK port_50051)
endif()

# A robot with a camera against a policy trained on pixels, through the real binaries.
if(TARGET vlmhrl-server AND TARGET vlmhrl AND TARGET vlmhrl-agent AND TARGET vlmhrl-train)
  add_test(NAME client_camera_robot
           COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/camera_robot_test.sh $<TARGET_FILE:vlmhrl-train>
                   $<TARGET_FILE:vlmhrl-server> $<TARGET_FILE:vlmhrl> $<TARGET_FILE:vlmhrl-agent>
           WORKING_DIRECTORY ${CMAKE_SOURCE_DIR})
  set_tests_properties(client_camera_robot PROPERTIES TIMEOUT 240)
endif()

# docs/robots.md's example robots (C++ and Python) against a server with a declared task.
if(TARGET vlmhrl-server AND TARGET vlmhrl AND TARGET vlmhrl-example-robot)
  add_test(NAME client_example_robots
           COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/example_robots_test.sh ${CMAKE_SOURCE_DIR}
                   $<TARGET_FILE:vlmhrl-server> $<TARGET_FILE:vlmhrl>
                   $<TARGET_FILE:vlmhrl-example-robot>)
  set_tests_properties(client_example_robots PROPERTIES TIMEOUT 240)
endif()
