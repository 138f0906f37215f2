if(NOT TARGET vlmhrl_skills)
  return()
endif()
# Every *_test.cc here is one GoogleTest binary linked against vlmhrl_skills.
file(GLOB test_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cc)
foreach(source ${test_sources})
  get_filename_component(name ${source} NAME_WE)
  vlmhrl_test(NAME skills_${name} SOURCES ${source} DEPS vlmhrl_skills)
endforeach()
