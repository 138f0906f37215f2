# model/: the tensor engine and the networks built on it. Knows nothing of env or gRPC.
file(GLOB model_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cc
     ${CMAKE_CURRENT_SOURCE_DIR}/src/*/*.cc)
if(NOT model_sources)
  return()  # nothing built yet
endif()
vlmhrl_library(NAME vlmhrl_model SOURCES ${model_sources}
               DEPS vlmhrl_base Eigen3::Eigen Threads::Threads nlohmann_json::nlohmann_json)
target_compile_definitions(vlmhrl_model PUBLIC
  VLMHRL_GPT2_ASSETS="${CMAKE_CURRENT_SOURCE_DIR}/assets/gpt2")

file(GLOB model_tool_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/tools/*.cc)
if(model_tool_sources)
  vlmhrl_executable(NAME vlmhrl-model SOURCES ${model_tool_sources} DEPS vlmhrl_model CLI11::CLI11)
endif()

# GCC 12 reports -Wmaybe-uninitialized from inside its own avx512fintrin.h when AVX-512
# shuffles are inlined (our GEMM's register transposes, Eigen's AVX-512 GEMM kernels): a false
# positive in the system header, silenced for the two files that instantiate them.
set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/src/gemm/avx512.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/src/gemm/portable.cc PROPERTIES
  COMPILE_OPTIONS -Wno-maybe-uninitialized)

# sqrt never sets errno here (its arguments are sums of squares), and with errno out of the
# way GCC vectorises the optimizer's loops (the square root of each element's moment).
set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/src/optim.cc PROPERTIES
  COMPILE_OPTIONS -fno-math-errno)

# The activations' loops clamp before their polynomials (ops/transcendental.h), and GCC
# specialises the polynomial's first steps into the clamp's branch. Without AVX-512's masks
# it then needs to execute those steps on every lane, which IEEE traps forbid, and left the
# GELU scalar on x86-64-v3 (a fifth of an HL forward). Nothing here enables traps, and the
# values are the same: the flag only lets the loops vectorise.
set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/src/ops/activation.cc PROPERTIES
  COMPILE_OPTIONS -fno-trapping-math)
