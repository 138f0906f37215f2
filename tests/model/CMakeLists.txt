if(TARGET vlmhrl_model)
  vlmhrl_module_tests(MODULE model DEPS vlmhrl_model)
endif()
