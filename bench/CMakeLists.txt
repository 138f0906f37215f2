# Benchmarks: built with everything else (they are cheap), never run by the tests.
if(TARGET vlmhrl_model AND BLAS_FOUND)
  # OpenBLAS is the yardstick only: it is linked here and nowhere in the engine.
  vlmhrl_executable(NAME vlmhrl-bench-gemm SOURCES gemm_bench.cc
                    DEPS vlmhrl_model ${BLAS_LIBRARIES})
endif()
if(TARGET vlmhrl_model)
  vlmhrl_executable(NAME vlmhrl-bench-gpt2 SOURCES gpt2_bench.cc DEPS vlmhrl_model)
  vlmhrl_executable(NAME vlmhrl-bench-flamingo SOURCES flamingo_bench.cc DEPS vlmhrl_model)
endif()
if(TARGET vlmhrl_agent)
  vlmhrl_executable(NAME vlmhrl-bench-hrl SOURCES hrl_bench.cc hrl_train_loop.cc DEPS vlmhrl_agent)
  if(TARGET vlmhrl_client AND TARGET vlmhrl-server)
    vlmhrl_executable(NAME vlmhrl-bench-serve SOURCES serve_bench.cc
                      DEPS vlmhrl_robot CLI11::CLI11)
    add_dependencies(vlmhrl-bench-serve vlmhrl-server)
  endif()
  if(TARGET vlmhrl_robot)
    vlmhrl_executable(NAME vlmhrl-bench-propose SOURCES propose_bench.cc
                      DEPS vlmhrl_robot CLI11::CLI11)
  endif()
endif()
if(TARGET vlmhrl_skills)
  vlmhrl_executable(NAME vlmhrl-bench-skill SOURCES skill_bench.cc DEPS vlmhrl_skills)
endif()
