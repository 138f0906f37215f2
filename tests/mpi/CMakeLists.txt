# Each trainer on two MPI processes against one (docs/scale-out.md): tests/mpi/equal_runs.sh.
# Without MPI in the build they are skipped with a message.
if(VLMHRL_MPI)
  set(vlmhrl_mpiexec ${MPIEXEC_EXECUTABLE})
else()
  set(vlmhrl_mpiexec "")
endif()

function(vlmhrl_mpi_test name target short full)
  if(NOT TARGET ${target})
    return()
  endif()
  add_test(NAME mpi_${name}
           COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/equal_runs.sh "${vlmhrl_mpiexec}" ${short} ${full}
                   -- $<TARGET_FILE:${target}> ${ARGN}
           WORKING_DIRECTORY ${CMAKE_SOURCE_DIR})
  set_tests_properties(mpi_${name} PROPERTIES TIMEOUT 300 SKIP_RETURN_CODE 77)
endfunction()

vlmhrl_mpi_test(hrl_data_parallel vlmhrl-train 150 450
                hrl --level DiscoverHiddenBallBlueBoxR2 --lm small --skills pretrained --seed 3
                --episodes 4 --minibatch 2 --epochs 2 --eval-interval 150 --eval-episodes 5
                --threads 1 --checkpoint-seconds 0)
vlmhrl_mpi_test(baseline_data_parallel vlmhrl-baseline 640 1280
                --threads 1 train --level GoToBallNeighborOpenRoomR2 --seed 2 --eval-every 1
                --eval-episodes 5)
# One imitation update, then one PPO update.
vlmhrl_mpi_test(skills_data_parallel vlmhrl-skills 640 1280
                --threads 1 train --skill GoTo --bc-frames 640 --seed 2 --eval-every 1
                --eval-episodes 5 --eval-gate 0 --checkpoint-seconds 0)
