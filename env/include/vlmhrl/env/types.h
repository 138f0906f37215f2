// Basic enums and constants of the BabyAI gridworld (docs/design/environment.md §1).
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <string_view>

namespace vlmhrl::env {

// Object type indices as they appear in channel 0 of the observation.
enum class Type : uint8_t {
  Unseen = 0,
  Empty = 1,
  Wall = 2,
  Floor = 3,
  Door = 4,
  Key = 5,
  Ball = 6,
  Box = 7,
  Goal = 8,
  Lava = 9,
  Agent = 10,
};
inline constexpr int kNumTypes = 11;

// Colour indices as they appear in channel 1 of the observation.
enum class Color : uint8_t { Red = 0, Green = 1, Blue = 2, Purple = 3, Yellow = 4, Grey = 5 };
inline constexpr int kNumColors = 6;

// The alphabetical colour order used for every random colour draw and every enumeration.
inline constexpr std::array<Color, kNumColors> kColorNames = {
    Color::Blue, Color::Green, Color::Grey, Color::Purple, Color::Red, Color::Yellow};

// Door state indices as they appear in channel 2 of the observation.
enum class DoorState : uint8_t { Open = 0, Closed = 1, Locked = 2 };

enum class Action : uint8_t {
  Left = 0,
  Right = 1,
  Forward = 2,
  Pickup = 3,
  Drop = 4,
  Toggle = 5,
  Done = 6,
};
inline constexpr int kNumActions = 7;

struct Vec2 {
  int x = 0;
  int y = 0;
  friend constexpr bool operator==(Vec2 a, Vec2 b) { return a.x == b.x && a.y == b.y; }
  friend constexpr Vec2 operator+(Vec2 a, Vec2 b) { return {a.x + b.x, a.y + b.y}; }
  friend constexpr Vec2 operator-(Vec2 a, Vec2 b) { return {a.x - b.x, a.y - b.y}; }
  friend constexpr Vec2 operator*(Vec2 a, int k) { return {a.x * k, a.y * k}; }
};

// Agent directions: 0 east (+x), 1 south (+y), 2 west (-x), 3 north (-y).
using Dir = int;
inline constexpr std::array<Vec2, 4> kDirVec = {Vec2{1, 0}, Vec2{0, 1}, Vec2{-1, 0}, Vec2{0, -1}};
inline constexpr Vec2 dir_vec(Dir d) {
  return kDirVec[static_cast<unsigned>(d) & 3u];
}
// Right vector R = (-F.y, F.x).
inline constexpr Vec2 right_vec(Dir d) {
  return {-dir_vec(d).y, dir_vec(d).x};
}

inline constexpr bool manhattan_adjacent(Vec2 a, Vec2 b) {
  int dx = a.x - b.x, dy = a.y - b.y;
  return (dx < 0 ? -dx : dx) + (dy < 0 ? -dy : dy) == 1;
}

// Observation geometry.
inline constexpr int kViewSize = 7;
inline constexpr int kObsSize = kViewSize * kViewSize * 3;  // 147
inline constexpr int kAgentViewX = 3;
inline constexpr int kAgentViewY = 6;

// Names used in mission text and scene files ("ball", "red", "open", "left", ...).
std::string_view type_name(Type t);
std::string_view color_name(Color c);
std::string_view door_state_name(DoorState s);
std::string_view action_name(Action a);
std::optional<Type> parse_type(std::string_view s);
std::optional<Color> parse_color(std::string_view s);
std::optional<DoorState> parse_door_state(std::string_view s);

// Position of a colour in kColorNames (0..5).
int color_name_index(Color c);

}  // namespace vlmhrl::env
