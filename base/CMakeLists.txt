# base/: what every module shares and nothing else: files written atomically.
vlmhrl_library(NAME vlmhrl_base SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/src/atomic_file.cc)
