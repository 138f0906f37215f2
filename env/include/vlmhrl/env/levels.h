// The paper's levels (docs/design/environment.md §8) and the level registry (name -> factory).
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "vlmhrl/env/env.h"
#include "vlmhrl/env/instr.h"
#include "vlmhrl/env/room_grid.h"
#include "vlmhrl/env/subgoals.h"

namespace vlmhrl::env {

// A RoomGrid level: reset() generates an episode from a seed
// (docs/design/environment.md §5.7-§5.8).
class Level {
 public:
  virtual ~Level() = default;
  virtual std::string_view name() const = 0;
  virtual RoomLayout layout() const { return RoomLayout{8, 1, 2}; }
  // The level's subgoal set (ids renumbered from 0).
  virtual const std::vector<Subgoal>& subgoals() const = 0;
  // Generates the episode into env: layout, objects, agent, mission (reset), max_steps;
  // step_count 0. Same seed, same episode.
  void reset(Env& env, uint64_t seed) const;

 protected:
  // Builds objects and agent on a freshly built RoomGrid and returns the mission.
  // Throws GenReject to resample.
  virtual Instr gen_mission(RoomGrid& rg) const = 0;
  // The paper's R2 levels force 128 steps; nullopt keeps the num_navs formula.
  virtual std::optional<int> fixed_max_steps() const { return 128; }
};

using LevelFactory = std::unique_ptr<Level> (*)();

struct LevelEntry {
  std::string_view name;
  LevelFactory make;
  bool testing;  // one of the three testing levels (else a basic skill level)
};

// Every registered level, basic levels first.
const std::vector<LevelEntry>& level_registry();
std::vector<std::string> level_names();
// Throws std::invalid_argument naming the level when unknown.
std::unique_ptr<Level> make_level(std::string_view name);

}  // namespace vlmhrl::env
