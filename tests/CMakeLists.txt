# One folder of tests per module, mirroring the source tree.
foreach(module base proto env model skills agent server client)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${module}/CMakeLists.txt)
    add_subdirectory(${module})
  endif()
endforeach()
add_subdirectory(fuzz)
add_subdirectory(mpi)

# Fails when any of our sources is not clang-formatted (scripts/format.sh fixes them).
add_test(NAME format.clang_format
         COMMAND ${CMAKE_SOURCE_DIR}/scripts/format.sh --check
         WORKING_DIRECTORY ${CMAKE_SOURCE_DIR})

# Fails when the server's adapter or the simulated robot reach past agent/ into model/, env/
# or skills/, or the generic server names any of them.
add_test(NAME layering.module_edges
         COMMAND ${CMAKE_SOURCE_DIR}/scripts/check-layering.sh
         WORKING_DIRECTORY ${CMAKE_SOURCE_DIR})
