#include "vlmhrl/env/types.h"

namespace vlmhrl::env {

namespace {
constexpr std::array<std::string_view, kNumTypes> kTypeNames = {
    "unseen", "empty", "wall", "floor", "door", "key", "ball", "box", "goal", "lava", "agent"};
constexpr std::array<std::string_view, kNumColors> kColorStr = {"red",    "green",  "blue",
                                                                "purple", "yellow", "grey"};
constexpr std::array<std::string_view, 3> kStateNames = {"open", "closed", "locked"};
constexpr std::array<std::string_view, kNumActions> kActionNames = {
    "left", "right", "forward", "pickup", "drop", "toggle", "done"};
}  // namespace

std::string_view type_name(Type t) {
  auto i = static_cast<size_t>(t);
  return i < kTypeNames.size() ? kTypeNames[i] : std::string_view("?");
}
std::string_view color_name(Color c) {
  auto i = static_cast<size_t>(c);
  return i < kColorStr.size() ? kColorStr[i] : std::string_view("?");
}
std::string_view door_state_name(DoorState s) {
  auto i = static_cast<size_t>(s);
  return i < kStateNames.size() ? kStateNames[i] : std::string_view("?");
}
std::string_view action_name(Action a) {
  auto i = static_cast<size_t>(a);
  return i < kActionNames.size() ? kActionNames[i] : std::string_view("?");
}
std::optional<Type> parse_type(std::string_view s) {
  for (size_t i = 0; i < kTypeNames.size(); ++i)
    if (kTypeNames[i] == s) return static_cast<Type>(i);
  return std::nullopt;
}
std::optional<Color> parse_color(std::string_view s) {
  for (size_t i = 0; i < kColorStr.size(); ++i)
    if (kColorStr[i] == s) return static_cast<Color>(i);
  return std::nullopt;
}
std::optional<DoorState> parse_door_state(std::string_view s) {
  for (size_t i = 0; i < kStateNames.size(); ++i)
    if (kStateNames[i] == s) return static_cast<DoorState>(i);
  return std::nullopt;
}
int color_name_index(Color c) {
  for (int i = 0; i < kNumColors; ++i)
    if (kColorNames[i] == c) return i;
  return -1;
}

}  // namespace vlmhrl::env
