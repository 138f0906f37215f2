# Helpers that keep every module's CMakeLists short and uniform.

set(VLMHRL_WARNINGS -Wall -Wextra -Wpedantic)

# vlmhrl_library(NAME name SOURCES ... [DEPS ...] [PRIVATE_DEPS ...])
# Static library whose public headers live in ${CMAKE_CURRENT_SOURCE_DIR}/include.
function(vlmhrl_library)
  cmake_parse_arguments(ARG "" "NAME" "SOURCES;DEPS;PRIVATE_DEPS" ${ARGN})
  add_library(${ARG_NAME} STATIC ${ARG_SOURCES})
  target_include_directories(${ARG_NAME} PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include
                             PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
  target_link_libraries(${ARG_NAME} PUBLIC ${ARG_DEPS} PRIVATE ${ARG_PRIVATE_DEPS})
  target_compile_options(${ARG_NAME} PRIVATE ${VLMHRL_WARNINGS})
endfunction()

# vlmhrl_executable(NAME name SOURCES ... [DEPS ...])
function(vlmhrl_executable)
  cmake_parse_arguments(ARG "" "NAME" "SOURCES;DEPS" ${ARGN})
  add_executable(${ARG_NAME} ${ARG_SOURCES})
  target_link_libraries(${ARG_NAME} PRIVATE ${ARG_DEPS})
  target_compile_options(${ARG_NAME} PRIVATE ${VLMHRL_WARNINGS})
endfunction()

# vlmhrl_test(NAME name SOURCES ... [DEPS ...] [TIMEOUT seconds])
# A GoogleTest binary; each TEST becomes one CTest test.
function(vlmhrl_test)
  cmake_parse_arguments(ARG "" "NAME;TIMEOUT" "SOURCES;DEPS" ${ARGN})
  if(NOT ARG_TIMEOUT)
    set(ARG_TIMEOUT 300)
  endif()
  add_executable(${ARG_NAME} ${ARG_SOURCES})
  target_link_libraries(${ARG_NAME} PRIVATE ${ARG_DEPS} GTest::gtest GTest::gtest_main)
  target_compile_options(${ARG_NAME} PRIVATE ${VLMHRL_WARNINGS})
  # CTest names carry the binary's name (env_grid_test.Grid.Walls), so `ctest -R env_`
  # selects one module's tests.
  gtest_discover_tests(${ARG_NAME} TEST_PREFIX ${ARG_NAME}. DISCOVERY_TIMEOUT 120
                       PROPERTIES TIMEOUT ${ARG_TIMEOUT}
                       WORKING_DIRECTORY ${CMAKE_SOURCE_DIR})
endfunction()

# vlmhrl_module_tests(MODULE name DEPS ... [DIR subfolder] [TIMEOUT seconds])
# Every *_test.cc in the calling folder (or its DIR subfolder) becomes one test binary
# <module>_<file stem>.
function(vlmhrl_module_tests)
  cmake_parse_arguments(ARG "" "MODULE;DIR;TIMEOUT" "DEPS" ${ARGN})
  set(dir ${CMAKE_CURRENT_SOURCE_DIR})
  if(ARG_DIR)
    set(dir ${dir}/${ARG_DIR})
  endif()
  file(GLOB sources CONFIGURE_DEPENDS ${dir}/*_test.cc)
  foreach(source ${sources})
    get_filename_component(stem ${source} NAME_WE)
    vlmhrl_test(NAME ${ARG_MODULE}_${stem} SOURCES ${source} DEPS ${ARG_DEPS}
                TIMEOUT ${ARG_TIMEOUT})
  endforeach()
endfunction()
