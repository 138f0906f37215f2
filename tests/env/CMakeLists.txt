if(TARGET vlmhrl_env)
  vlmhrl_module_tests(MODULE env DEPS vlmhrl_env)
endif()
