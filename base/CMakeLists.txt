# base/: what every module shares and nothing else: files written atomically, the build's
# revision, the PNG/JPEG codec.
set(vlmhrl_revision_source ${CMAKE_BINARY_DIR}/generated/build_revision.cc)
add_custom_target(vlmhrl_build_revision
                  COMMAND ${CMAKE_COMMAND} -DSRC=${CMAKE_SOURCE_DIR} -DOUT=${vlmhrl_revision_source}
                          -P ${CMAKE_SOURCE_DIR}/cmake/BuildRevision.cmake
                  BYPRODUCTS ${vlmhrl_revision_source}
                  COMMENT "build revision"
                  VERBATIM)
vlmhrl_library(NAME vlmhrl_base SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/src/atomic_file.cc
                                        ${CMAKE_CURRENT_SOURCE_DIR}/src/image_codec.cc
                                        ${vlmhrl_revision_source}
               PRIVATE_DEPS PNG::PNG JPEG::JPEG)
add_dependencies(vlmhrl_base vlmhrl_build_revision)
