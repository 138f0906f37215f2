// The scene JSON loader (a scene replays an episode step by step): any text either loads, and
// then replays without crashing, or is refused with an exception.
#include <exception>
#include <string>
#include <string_view>

#include "fuzz_target.h"
#include "vlmhrl/env/env.h"
#include "vlmhrl/env/levels.h"
#include "vlmhrl/env/scene.h"

namespace vlmhrl::fuzz {

void FuzzOne(const std::uint8_t* data, std::size_t size) {
  try {
    env::Scene scene = env::load_scene(std::string_view(reinterpret_cast<const char*>(data), size));
    (void)env::replay_trace(scene);
  } catch (const std::exception&) {
    // refused with a message
  }
}

std::vector<std::string> Seeds() {
  std::vector<std::string> out;
  for (const char* level : {"DiscoverHiddenBallBlueBoxR2", "GoToBallNeighborOpenRoomR2",
                            "MoveToNeighborClosedRoomR2"}) {
    env::Env e;
    env::make_level(level)->reset(e, 7);
    out.push_back(env::save_scene(
        e, {env::Action::Forward, env::Action::Left, env::Action::Pickup, env::Action::Toggle}));
  }
  return out;
}

}  // namespace vlmhrl::fuzz
