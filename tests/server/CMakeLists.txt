if(NOT TARGET vlmhrl_server)
  return()
endif()
# Every *_test.cc here is one GoogleTest binary linked against vlmhrl_server.
file(GLOB test_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cc)
# Like vlmhrl_test, but each CTest name carries the binary's name (server_<stem>.Suite.Test)
# so `ctest -R 'server_'` selects exactly these tests.
foreach(source ${test_sources})
  get_filename_component(name ${source} NAME_WE)
  set(target server_${name})
  add_executable(${target} ${source})
  target_link_libraries(${target} PRIVATE vlmhrl_server gRPC::grpc++ OpenCV::core OpenCV::imgcodecs GTest::gtest GTest::gtest_main)
  target_compile_options(${target} PRIVATE ${VLMHRL_WARNINGS})
  gtest_discover_tests(${target} TEST_PREFIX ${target}. DISCOVERY_TIMEOUT 120
                       PROPERTIES TIMEOUT 120 WORKING_DIRECTORY ${CMAKE_SOURCE_DIR})
endforeach()

# app/: the Flamingo adapter and the HIGH_LEVEL backend (server/app/), when agent/ is built.
if(TARGET vlmhrl_server_app)
  file(GLOB app_test_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/app/*_test.cc)
  foreach(source ${app_test_sources})
    get_filename_component(name ${source} NAME_WE)
    set(target server_app_${name})
    add_executable(${target} ${source})
    target_link_libraries(${target} PRIVATE vlmhrl_server_app GTest::gtest GTest::gtest_main)
    target_compile_options(${target} PRIVATE ${VLMHRL_WARNINGS})
    gtest_discover_tests(${target} TEST_PREFIX ${target}. DISCOVERY_TIMEOUT 120
                         PROPERTIES TIMEOUT 300 WORKING_DIRECTORY ${CMAKE_SOURCE_DIR})
  endforeach()
endif()

# docker/Dockerfile's ENTRYPOINT uses flags the real binary accepts.
if(TARGET vlmhrl-server)
  add_test(NAME server_dockerfile_flags
           COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/dockerfile_flags_test.sh
                   $<TARGET_FILE:vlmhrl-server> ${CMAKE_SOURCE_DIR}/docker/Dockerfile)
endif()
