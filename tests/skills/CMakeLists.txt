if(TARGET vlmhrl_skills)
  vlmhrl_module_tests(MODULE skills DEPS vlmhrl_skills TIMEOUT 600)
endif()
