// The cell grid and the room layout it is divided into (docs/design/environment.md §5.1).
#pragma once

#include <vector>

#include "vlmhrl/env/object.h"
#include "vlmhrl/env/types.h"

namespace vlmhrl::env {

// Row-major cells holding object ids (kNoObj = empty cell).
class Grid {
 public:
  Grid() = default;
  Grid(int width, int height) : w_(width), h_(height), cells_(size_t(width) * height, kNoObj) {}

  int width() const { return w_; }
  int height() const { return h_; }
  bool in_bounds(int x, int y) const { return x >= 0 && y >= 0 && x < w_ && y < h_; }
  bool in_bounds(Vec2 p) const { return in_bounds(p.x, p.y); }
  // Caller guarantees in_bounds.
  ObjId get(int x, int y) const { return cells_[size_t(y) * w_ + x]; }
  ObjId get(Vec2 p) const { return get(p.x, p.y); }
  void set(int x, int y, ObjId id) { cells_[size_t(y) * w_ + x] = id; }
  void set(Vec2 p, ObjId id) { set(p.x, p.y, id); }
  // kNoObj when out of bounds.
  ObjId at(Vec2 p) const { return in_bounds(p) ? get(p) : kNoObj; }
  const std::vector<ObjId>& cells() const { return cells_; }

 private:
  int w_ = 0, h_ = 0;
  std::vector<ObjId> cells_;
};

// Rooms of room_size x room_size cells (walls included), neighbours share a wall line.
struct RoomLayout {
  int room_size = 8;
  int num_rows = 1;
  int num_cols = 2;

  int grid_width() const { return (room_size - 1) * num_cols + 1; }
  int grid_height() const { return (room_size - 1) * num_rows + 1; }
  // Room (i = column, j = row) holding a cell; a shared-wall cell belongs to the room to its
  // right / below.
  Vec2 room_from_pos(Vec2 p) const { return {p.x / (room_size - 1), p.y / (room_size - 1)}; }
  Vec2 room_top(Vec2 room) const { return {room.x * (room_size - 1), room.y * (room_size - 1)}; }
  // top <= p < top + size (walls included).
  bool pos_inside(Vec2 room, Vec2 p) const {
    Vec2 t = room_top(room);
    return p.x >= t.x && p.y >= t.y && p.x < t.x + room_size && p.y < t.y + room_size;
  }
  bool operator==(const RoomLayout&) const = default;
};

}  // namespace vlmhrl::env
