// Helpers shared by the env tests: small scene documents for load_scene().
#pragma once

#include <string>

#include "vlmhrl/env/scene.h"

namespace vlmhrl::env::testing {

// The 15x8 two-room layout with a solid middle wall (doors go in objects).
inline std::string two_room_rows() {
  return R"(["###############","#......#......#","#......#......#","#......#......#",
            "#......#......#","#......#......#","#......#......#","###############"])";
}

// A scene document: objects, agent and mission are JSON fragments.
inline std::string scene_json(const std::string& objects, int ax, int ay, int dir,
                              const std::string& mission = "null",
                              const std::string& carrying = "null", int max_steps = 128,
                              const std::string& extra = "") {
  return std::string(R"({"format": "babyai-scene/1", "width": 15, "height": 8,
    "rooms": {"room_size": 8, "num_rows": 1, "num_cols": 2}, "rows": )") +
         two_room_rows() + R"(, "objects": [)" + objects + R"(], "agent": {"x": )" +
         std::to_string(ax) + R"(, "y": )" + std::to_string(ay) + R"(, "dir": )" +
         std::to_string(dir) + R"(}, "carrying": )" + carrying + R"(, "mission": )" + mission +
         R"(, "max_steps": )" + std::to_string(max_steps) + extra + "}";
}

inline Scene load(const std::string& objects, int ax, int ay, int dir,
                  const std::string& mission = "null", const std::string& carrying = "null",
                  int max_steps = 128, const std::string& extra = "") {
  return load_scene(scene_json(objects, ax, ay, dir, mission, carrying, max_steps, extra));
}

}  // namespace vlmhrl::env::testing
