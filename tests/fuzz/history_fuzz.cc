// The history builder: the input is a goal and a sequence of finished subgoals (text, steps,
// outcome); both history modes must keep their invariants: one media flag per token, as many
// flags as images, decisions at increasing token positions inside the sequence.
#include <string>
#include <string_view>

#include "fuzz_target.h"
#include "vlmhrl/agent/history.h"
#include "vlmhrl/model/bpe_tokenizer.h"

namespace vlmhrl::fuzz {
namespace {

// Splits the input at 0xFF bytes: the goal, then per subgoal a control byte (steps, outcome)
// followed by its text.
void build(std::string_view in, agent::HistoryMode mode, const model::BpeTokenizer& tok) {
  agent::HistoryBuilder b(tok, mode);
  std::size_t cut = in.find('\xff');
  b.start(in.substr(0, cut));
  while (cut != std::string_view::npos && b.num_subgoals() < 64) {
    in.remove_prefix(cut + 1);
    cut = in.find('\xff');
    std::string_view part = in.substr(0, cut);
    const unsigned char control = part.empty() ? 0 : static_cast<unsigned char>(part[0]);
    if (!part.empty()) part.remove_prefix(1);
    const int steps = 1 + control % 16;
    const auto outcome = static_cast<agent::SubgoalOutcome>((control / 16) % 3);
    b.add_subgoal(part, steps, outcome);
  }
  const agent::TokenizedHistory& h = b.history();
  require(h.media_locations.size() == h.ids.size(), "one media flag per token");
  std::size_t flags = 0;
  for (std::uint8_t f : h.media_locations) flags += f != 0 ? 1 : 0;
  require(flags == h.media.size(), "as many media flags as images");
  for (std::size_t i = 0; i < h.decision_positions.size(); ++i) {
    require(h.decision_positions[i] >= 0 &&
                static_cast<std::size_t>(h.decision_positions[i]) < h.ids.size(),
            "decisions inside the sequence");
    require(i == 0 || h.decision_positions[i] > h.decision_positions[i - 1],
            "decisions in increasing order");
  }
}

}  // namespace

void FuzzOne(const std::uint8_t* data, std::size_t size) {
  static const model::BpeTokenizer tokenizer = model::BpeTokenizer::from_default_dir();
  const std::string_view in(reinterpret_cast<const char*>(data), size);
  build(in, agent::HistoryMode::kAbstract, tokenizer);
  build(in, agent::HistoryMode::kFull, tokenizer);
}

std::vector<std::string> Seeds() {
  return {std::string("pick up the red ball\xff\x13open the blue box\xff\x25go to the green ball"),
          std::string("go to the ball\xff\x01\xff\xff\x2fpick up the key")};
}

}  // namespace vlmhrl::fuzz
