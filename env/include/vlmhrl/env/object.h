// World objects (docs/design/environment.md §2). Objects live in a pool owned by the Env and are
// referred to by ObjId, so identity is stable through pickup, drop and box contents.
#pragma once

#include <cstdint>
#include <optional>

#include "vlmhrl/env/types.h"

namespace vlmhrl::env {

using ObjId = int32_t;
inline constexpr ObjId kNoObj = -1;

// cur_pos conventions: on the grid (x,y); carried (-1,-1); removed or hidden: no position.
inline constexpr Vec2 kCarriedPos{-1, -1};

struct Object {
  Type type = Type::Empty;
  Color color = Color::Blue;
  bool is_open = false;     // doors
  bool is_locked = false;   // doors
  ObjId contains = kNoObj;  // boxes
  std::optional<Vec2> init_pos;
  std::optional<Vec2> cur_pos;

  // Door state index: open wins over locked (docs/design/environment.md §1.3).
  DoorState door_state() const {
    if (is_open) return DoorState::Open;
    return is_locked ? DoorState::Locked : DoorState::Closed;
  }
  uint8_t state_idx() const {
    return type == Type::Door ? static_cast<uint8_t>(door_state()) : uint8_t{0};
  }
  bool can_overlap() const {
    switch (type) {
      case Type::Door:
        return is_open;
      case Type::Floor:
      case Type::Goal:
      case Type::Lava:
      case Type::Empty:
        return true;
      default:
        return false;
    }
  }
  bool can_pickup() const { return type == Type::Key || type == Type::Ball || type == Type::Box; }
  // Walls and doors that are not open block sight.
  bool opaque() const { return type == Type::Wall || (type == Type::Door && !is_open); }
};

}  // namespace vlmhrl::env
