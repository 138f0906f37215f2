# Fuzz harnesses (fuzz_target.h). Always: one replay binary per harness, run by CTest over its
# seeds and its committed corpus (tests/fuzz/corpus/<name>/). With -DVLMHRL_FUZZ=ON and clang:
# libFuzzer binaries vlmhrl-fuzz-<name> (scripts/fuzz.sh builds and runs them).
if(NOT TARGET vlmhrl_server_app OR NOT TARGET vlmhrl_agent)
  return()
endif()
set(fuzz_harnesses
    request:vlmhrl_server_app
    scene:vlmhrl_env
    safetensors:vlmhrl_model
    tokenizer:vlmhrl_model
    history:vlmhrl_agent)
option(VLMHRL_FUZZ "build libFuzzer harnesses (needs clang)" OFF)
foreach(entry ${fuzz_harnesses})
  string(REPLACE ":" ";" parts ${entry})
  list(GET parts 0 name)
  list(GET parts 1 dep)
  set(harness ${CMAKE_CURRENT_SOURCE_DIR}/${name}_fuzz.cc)
  add_executable(fuzz_replay_${name} ${harness} ${CMAKE_CURRENT_SOURCE_DIR}/replay_main.cc
                                     ${CMAKE_CURRENT_SOURCE_DIR}/fuzz_support.cc)
  target_link_libraries(fuzz_replay_${name} PRIVATE ${dep})
  target_compile_options(fuzz_replay_${name} PRIVATE ${VLMHRL_WARNINGS})
  file(MAKE_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${name})
  add_test(NAME fuzz_replay_${name}
           COMMAND fuzz_replay_${name} ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${name})
  set_tests_properties(fuzz_replay_${name} PROPERTIES TIMEOUT 300)
  if(VLMHRL_FUZZ)
    if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
      message(FATAL_ERROR "VLMHRL_FUZZ needs clang (CXX=clang++)")
    endif()
    add_executable(vlmhrl-fuzz-${name} ${harness} ${CMAKE_CURRENT_SOURCE_DIR}/fuzz_entry.cc
                                       ${CMAKE_CURRENT_SOURCE_DIR}/fuzz_support.cc)
    target_link_libraries(vlmhrl-fuzz-${name} PRIVATE ${dep})
    target_compile_options(vlmhrl-fuzz-${name} PRIVATE -fsanitize=fuzzer)
    target_link_options(vlmhrl-fuzz-${name} PRIVATE -fsanitize=fuzzer)
  endif()
endforeach()
