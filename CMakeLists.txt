cmake_minimum_required(VERSION 3.25)
project(vlmhrl VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_CXX_FLAGS_RELEASE "-O3 -DNDEBUG")

# The portable default is x86-64-v3 (AVX2); benchmarks, `make demo` and `make test` run where
# they are built and pass -DVLMHRL_NATIVE=ON, which enables AVX-512 on these machines.
option(VLMHRL_NATIVE "Compile for the build machine (-march=native)" OFF)
set(VLMHRL_MARCH "x86-64-v3" CACHE STRING "-march value when VLMHRL_NATIVE is OFF")
if(VLMHRL_NATIVE)
  add_compile_options(-march=native)
else()
  add_compile_options(-march=${VLMHRL_MARCH})
endif()

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
  set(CMAKE_C_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
endif()

list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(VlmhrlDependencies)
include(VlmhrlTargets)

enable_testing()
include(GoogleTest)

# Modules in dependency order. Each defines one library `vlmhrl_<module>` with its public
# headers under <module>/include/vlmhrl/<module>/ and its tools; tests live in tests/<module>/.
foreach(module base proto env model skills agent server client bench)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${module}/CMakeLists.txt)
    add_subdirectory(${module})
  endif()
endforeach()
add_subdirectory(tests)
