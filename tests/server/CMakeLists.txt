if(NOT TARGET vlmhrl_server)
  return()
endif()
# Every *_test.cc here is one test binary server_<stem>; app/ holds the tests of the Flamingo
# adapter and the HIGH_LEVEL backend (server/app/), built when agent/ is.
vlmhrl_module_tests(MODULE server DEPS vlmhrl_server gRPC::grpc++ OpenCV::core OpenCV::imgcodecs
                    TIMEOUT 120)
if(TARGET vlmhrl_server_app)
  vlmhrl_module_tests(MODULE server_app DIR app DEPS vlmhrl_server_app TIMEOUT 300)
endif()

# docker/Dockerfile's ENTRYPOINT uses flags the real binary accepts.
if(TARGET vlmhrl-server)
  add_test(NAME server_dockerfile_flags
           COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/dockerfile_flags_test.sh
                   $<TARGET_FILE:vlmhrl-server> ${CMAKE_SOURCE_DIR}/docker/Dockerfile)
endif()

# vlmhrl-server's address file and its refusal of an unwritable data folder.
if(TARGET vlmhrl-server AND TARGET vlmhrl)
  add_test(NAME server_startup
           COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/startup_test.sh $<TARGET_FILE:vlmhrl-server>
                   $<TARGET_FILE:vlmhrl>)
  set_tests_properties(server_startup PROPERTIES TIMEOUT 60)
endif()
