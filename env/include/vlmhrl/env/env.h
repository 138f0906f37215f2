// The BabyAI environment: world state, dynamics (docs/design/environment.md §3) and observation
// (docs/design/environment.md §4).
//
// Env is a plain value: copying it gives an independent simulation (the expert planner and
// tests simulate on copies). No globals; each Env owns its random generator.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "vlmhrl/env/grid.h"
#include "vlmhrl/env/instr.h"
#include "vlmhrl/env/object.h"
#include "vlmhrl/env/observation.h"
#include "vlmhrl/env/rng.h"
#include "vlmhrl/env/types.h"

namespace vlmhrl::env {

struct StepResult {
  double reward = 0.0;
  bool terminated = false;
  bool truncated = false;
  bool has_status = false;  // false when the env has no mission
  Status status = Status::Continue;
  bool done() const { return terminated || truncated; }
};

// Success reward 1 - 0.9 * (step_count / max_steps), in this order, in double, each operation
// rounded on its own (never a fused multiply-add), so the value is bit-identical everywhere.
double success_reward(int step_count, int max_steps);

class Env {
 public:
  Env() = default;

  // ---- World construction -------------------------------------------------------------
  // Empty grid of the layout's size (no walls), empty object pool, no mission, counters 0.
  void clear(const RoomLayout& layout);
  // Empty grid of an explicit size (may be smaller than the layout covers).
  void clear(int width, int height, const RoomLayout& layout);
  // Adds an object to the pool (not to the grid).
  ObjId add_object(const Object& o);
  ObjId add_object(Type t, Color c);
  // Puts a pool object on cell p (init_pos = cur_pos = p).
  void place_at(ObjId id, Vec2 p);
  // Adds a new object and puts it on p.
  ObjId put_new(Type t, Color c, Vec2 p);
  // Grey wall lines (new wall objects).
  void wall_rect(int x, int y, int w, int h);

  // ---- State access -------------------------------------------------------------------
  const Grid& grid() const { return grid_; }
  Grid& mutable_grid() { return grid_; }
  int width() const { return grid_.width(); }
  int height() const { return grid_.height(); }
  const RoomLayout& layout() const { return layout_; }
  Vec2 room_from_pos(Vec2 p) const { return layout_.room_from_pos(p); }
  // Object on cell p, kNoObj when empty or out of bounds.
  ObjId cell(Vec2 p) const { return grid_.at(p); }
  ObjId cell(int x, int y) const { return grid_.at({x, y}); }
  const Object& object(ObjId id) const { return objects_[static_cast<size_t>(id)]; }
  Object& mutable_object(ObjId id) { return objects_[static_cast<size_t>(id)]; }
  const std::vector<Object>& objects() const { return objects_; }
  int num_objects() const { return static_cast<int>(objects_.size()); }

  Vec2 agent_pos() const { return agent_pos_; }
  Dir agent_dir() const { return agent_dir_; }
  void set_agent(Vec2 p, Dir d) { agent_pos_ = p, agent_dir_ = d & 3; }
  Vec2 front_pos() const { return agent_pos_ + dir_vec(agent_dir_); }
  ObjId carrying() const { return carrying_; }
  // Makes id the carried object (cur_pos = (-1,-1)); kNoObj empties the hand.
  void set_carrying(ObjId id);

  int step_count() const { return step_count_; }
  // Changes whenever the grid is cleared (every level reset), so that observers that keep
  // per-episode memory can tell a new episode from the next step of the old one.
  std::uint64_t episode_serial() const { return episode_serial_; }
  void set_step_count(int n) { step_count_ = n; }
  int max_steps() const { return max_steps_; }
  void set_max_steps(int n) { max_steps_ = n; }
  bool grid_changed() const { return grid_changed_; }
  ObjId box_opened() const { return box_opened_; }

  Rng& rng() { return rng_; }

  // ---- Mission ------------------------------------------------------------------------
  bool has_mission() const { return has_mission_; }
  const Instr& mission_instr() const { return mission_; }
  Instr& mutable_mission_instr() { return mission_; }
  const std::string& mission() const { return mission_text_; }
  // Installs a mission (text = instr.surface(*this)) and resets its verifier.
  void set_mission(const Instr& instr);
  // Installs a mission with an explicit text, without resetting it.
  void set_mission_raw(const Instr& instr, std::string text);
  void clear_mission();

  // ---- Dynamics and observation -------------------------------------------------------
  StepResult step(Action a);
  // Writes the 147-byte observation (flat (vx*7+vy)*3+c) into out; optionally the
  // visibility mask.
  void observe(uint8_t* out) const;
  void observe(uint8_t* out, VisMask* mask) const;
  VisMask visibility() const;
  // World position of view cell (vx, vy) (may be outside the grid).
  Vec2 view_to_world(int vx, int vy) const {
    return vlmhrl::env::view_to_world(agent_pos_, agent_dir_, vx, vy);
  }
  // Full-grid encoding without mask and agent, flat (x*H + y)*3 + c, W*H*3 bytes.
  void encode_grid(uint8_t* out) const;

 private:
  Grid grid_;
  RoomLayout layout_;
  std::vector<Object> objects_;
  Vec2 agent_pos_{0, 0};
  Dir agent_dir_ = 0;
  ObjId carrying_ = kNoObj;
  int step_count_ = 0;
  std::uint64_t episode_serial_ = 0;
  int max_steps_ = 128;
  bool grid_changed_ = false;
  ObjId box_opened_ = kNoObj;
  bool has_mission_ = false;
  Instr mission_;
  std::string mission_text_;
  Rng rng_;
};

// Encoding of one object: (type, COLOR_TO_IDX colour, state).
inline void encode_object(const Object& o, uint8_t* out3) {
  out3[0] = static_cast<uint8_t>(o.type);
  out3[1] = static_cast<uint8_t>(o.color);
  out3[2] = o.state_idx();
}

}  // namespace vlmhrl::env
