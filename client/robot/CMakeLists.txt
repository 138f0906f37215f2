# client/robot/: what a simulated robot needs beside the client library: the wire form of its
# observations and subgoal runs, the retry policy, and the skill executors that run a subgoal
# through the server (RunSkill) or record it. Used by vlmhrl-agent and the serving benchmarks.
file(GLOB robot_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cc)
vlmhrl_library(NAME vlmhrl_robot SOURCES ${robot_sources}
               DEPS vlmhrl_client vlmhrl_agent)
