if(TARGET vlmhrl_agent)
  vlmhrl_module_tests(MODULE agent DEPS vlmhrl_agent)
endif()

# The sweep runner end to end through the binary (it starts processes).
if(TARGET vlmhrl-train AND TARGET vlmhrl-baseline)
  add_test(NAME agent_sweep_runner
           COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/sweep_test.sh $<TARGET_FILE:vlmhrl-train>
           WORKING_DIRECTORY ${CMAKE_SOURCE_DIR})
  set_tests_properties(agent_sweep_runner PROPERTIES TIMEOUT 300)
endif()

