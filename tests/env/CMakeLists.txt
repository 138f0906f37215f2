if(TARGET vlmhrl_env)
  vlmhrl_module_tests(MODULE env DEPS vlmhrl_env)
endif()

# vlmhrl-env render's refusals of outputs that cannot hold what was asked.
if(TARGET vlmhrl-env)
  add_test(NAME env_render_cli COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/render_cli_test.sh
                                       $<TARGET_FILE:vlmhrl-env>)
endif()
