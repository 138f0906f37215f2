if(TARGET vlmhrl_base)
  vlmhrl_module_tests(MODULE base DEPS vlmhrl_base)
endif()
