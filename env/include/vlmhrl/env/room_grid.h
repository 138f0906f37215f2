// RoomGrid layout and the generation helpers levels are written with
// (docs/design/environment.md §5).
#pragma once

#include <array>
#include <functional>
#include <optional>
#include <stdexcept>
#include <utility>
#include <vector>

#include "vlmhrl/env/env.h"

namespace vlmhrl::env {

// Thrown by generation helpers and levels to reject the current layout and resample.
struct GenReject : std::runtime_error {
  using std::runtime_error::runtime_error;
};

struct Room {
  Vec2 top{0, 0};
  Vec2 size{0, 0};
  // Wall sides: 0 right, 1 down, 2 left, 3 up.
  std::array<bool, 4> has_neighbor{};
  std::array<Vec2, 4> neighbor{};  // room (i, j) on that side
  std::array<std::optional<Vec2>, 4> door_pos;
  std::array<ObjId, 4> doors{kNoObj, kNoObj, kNoObj, kNoObj};
  std::array<bool, 4> open_wall{};  // remove_wall
  bool locked = false;
  std::vector<ObjId> objs;  // objects added with add_object (not doors)
};

// Generation context over an Env: build() lays out the walls and door slots; the helpers
// draw from the env's random generator in the reference order.
class RoomGrid {
 public:
  RoomGrid(Env& env, const RoomLayout& layout) : env_(env), layout_(layout) {}

  // Clears env, draws the rooms' walls and door slots, puts the agent at the default
  // position (centre of the middle room, dir 0).
  void build();

  Env& env() { return env_; }
  Rng& rng() { return env_.rng(); }
  const RoomLayout& layout() const { return layout_; }
  Room& room(int i, int j) { return rooms_[size_t(j) * layout_.num_cols + i]; }
  Room& room_at(Vec2 p) {
    Vec2 r = layout_.room_from_pos(p);
    return room(r.x, r.y);
  }

  Color rand_color() { return kColorNames[rng().below(kNumColors)]; }
  template <typename T>
  T rand_elem(const std::vector<T>& v) {
    return v[rng().below(v.size())];
  }
  bool rand_bool() { return rng().below(2) == 0; }

  // Places a pool object at a random empty cell of [top, top + size) clipped to the grid,
  // never on the agent; reject(p) true rejects. Throws GenReject after max_tries.
  Vec2 place_obj(ObjId id, Vec2 top, Vec2 size, const std::function<bool(Vec2)>& reject,
                 int max_tries);
  ObjId add_door(int i, int j, std::optional<int> door_idx = std::nullopt,
                 std::optional<Color> color = std::nullopt,
                 std::optional<bool> locked = std::nullopt, bool is_open = false);
  // New object in room (i, j), not on or 4-adjacent to the agent.
  ObjId add_object(int i, int j, std::optional<Type> kind = std::nullopt,
                   std::optional<Color> color = std::nullopt);
  std::vector<ObjId> add_distractors(std::optional<int> i, std::optional<int> j, int n,
                                     bool all_unique = true,
                                     const std::vector<std::pair<Type, Color>>& exclude = {});
  // Random free cell and direction until the front cell is empty or a wall.
  Vec2 place_agent(std::optional<int> i = std::nullopt, std::optional<int> j = std::nullopt,
                   bool rand_dir = true);
  void remove_wall(int i, int j, int wall_idx);
  // Every non-wall object reachable from the agent through empty cells and doors.
  bool objs_reachable() const;
  void check_objs_reachable() const {
    if (!objs_reachable()) throw GenReject("unreachable object");
  }

 private:
  Env& env_;
  RoomLayout layout_;
  std::vector<Room> rooms_;
};

}  // namespace vlmhrl::env
