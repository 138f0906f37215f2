if(TARGET vlmhrl_agent)
  vlmhrl_module_tests(MODULE agent DEPS vlmhrl_agent)
endif()
