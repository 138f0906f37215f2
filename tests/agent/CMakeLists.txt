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

# One run on two MPI processes against the same run on one (docs/scale-out.md). Skipped, with
# a message, when the build has no MPI.
if(TARGET vlmhrl-train)
  if(VLMHRL_MPI)
    set(vlmhrl_mpiexec ${MPIEXEC_EXECUTABLE})
  else()
    set(vlmhrl_mpiexec "")
  endif()
  add_test(NAME agent_mpi_data_parallel
           COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/mpi_train_test.sh $<TARGET_FILE:vlmhrl-train>
                   "${vlmhrl_mpiexec}"
           WORKING_DIRECTORY ${CMAKE_SOURCE_DIR})
  set_tests_properties(agent_mpi_data_parallel PROPERTIES TIMEOUT 300 SKIP_RETURN_CODE 77)
endif()
