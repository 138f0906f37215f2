# base/: what every module shares and nothing else: files written atomically, the build's
# revision, the PNG/JPEG codec, the process group of a data-parallel run.
set(vlmhrl_revision_source ${CMAKE_BINARY_DIR}/generated/build_revision.cc)
add_custom_target(vlmhrl_build_revision
                  COMMAND ${CMAKE_COMMAND} -DSRC=${CMAKE_SOURCE_DIR} -DOUT=${vlmhrl_revision_source}
                          -P ${CMAKE_SOURCE_DIR}/cmake/BuildRevision.cmake
                  BYPRODUCTS ${vlmhrl_revision_source}
                  COMMENT "build revision"
                  VERBATIM)
vlmhrl_library(NAME vlmhrl_base SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/src/atomic_file.cc
                                        ${CMAKE_CURRENT_SOURCE_DIR}/src/image_codec.cc
                                        ${CMAKE_CURRENT_SOURCE_DIR}/src/communicator.cc
                                        ${vlmhrl_revision_source}
               PRIVATE_DEPS PNG::PNG JPEG::JPEG)
add_dependencies(vlmhrl_base vlmhrl_build_revision)

# process_group(): MPI's world under an MPI launcher. A library of its own so that only the
# training programs link MPI (the server and the clients never do).
if(VLMHRL_MPI)
  vlmhrl_library(NAME vlmhrl_process_group
                 SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/src/process_group.cc
                         ${CMAKE_CURRENT_SOURCE_DIR}/src/mpi_communicator.cc
                 DEPS vlmhrl_base PRIVATE_DEPS MPI::MPI_CXX)
  target_compile_definitions(vlmhrl_process_group PUBLIC VLMHRL_HAVE_MPI=1)
else()
  vlmhrl_library(NAME vlmhrl_process_group
                 SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/src/process_group.cc
                         ${CMAKE_CURRENT_SOURCE_DIR}/src/no_mpi.cc
                 DEPS vlmhrl_base)
endif()
