# skills/: the BabyAI 1.1 ACModel skill network, its training (behaviour cloning / DAgger
# from the expert, BabyAI PPO), the skill library and the primitive-action baseline.
file(GLOB skills_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cc)
if(NOT skills_sources OR NOT TARGET vlmhrl_env OR NOT TARGET vlmhrl_model)
  return()
endif()
vlmhrl_library(NAME vlmhrl_skills SOURCES ${skills_sources}
               DEPS vlmhrl_env vlmhrl_model nlohmann_json::nlohmann_json)
target_compile_definitions(vlmhrl_skills PUBLIC
  VLMHRL_SKILLS_PRETRAINED="${CMAKE_CURRENT_SOURCE_DIR}/pretrained")

vlmhrl_executable(NAME vlmhrl-skills SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/tools/skills_main.cc
                                           ${CMAKE_CURRENT_SOURCE_DIR}/tools/forward_command.cc
                  DEPS vlmhrl_skills vlmhrl_process_group CLI11::CLI11)
vlmhrl_executable(NAME vlmhrl-baseline SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/tools/baseline_main.cc
                  DEPS vlmhrl_skills vlmhrl_process_group CLI11::CLI11)
