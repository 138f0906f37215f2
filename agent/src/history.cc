#include "vlmhrl/agent/history.h"

#include <stdexcept>
#include <string>

#include "vlmhrl/model/bpe_tokenizer.h"

namespace vlmhrl::agent {

std::string_view outcome_text(SubgoalOutcome outcome) {
  switch (outcome) {
    case SubgoalOutcome::kSuccess:
      return "[Success]";
    case SubgoalOutcome::kFailure:
      return "[Failure]";
    case SubgoalOutcome::kInProgress:
      return "[InProgress]";
  }
  throw std::invalid_argument("outcome_text: unknown outcome");
}

HistoryBuilder::HistoryBuilder(const model::BpeTokenizer& tokenizer, HistoryMode mode,
                               HistoryStyle style)
    : tokenizer_(tokenizer), mode_(mode), style_(style) {}

void HistoryBuilder::start(std::string_view goal) {
  history_ = TokenizedHistory{};
  num_subgoals_ = 0;
  started_ = true;
  if (style_ == HistoryStyle::kAuthor) {
    append_text("[prior knowledge: ]Mission: " + std::string(goal));
  } else {
    append_text(goal);
  }
  append_image_group(-1, {0});
  append_text(style_ == HistoryStyle::kAuthor ? "[start]" : "[Start]");
  push_decision();
}

void HistoryBuilder::add_subgoal(std::string_view text, int steps, SubgoalOutcome outcome) {
  if (!started_) throw std::logic_error("HistoryBuilder::add_subgoal: start() not called");
  if (steps < 1) {
    throw std::invalid_argument("HistoryBuilder::add_subgoal: steps must be >= 1, got " +
                                std::to_string(steps));
  }
  append_text(style_ == HistoryStyle::kAuthor ? std::string(text) + "!" : std::string(text));
  std::vector<int> kept;
  if (mode_ == HistoryMode::kFull) {
    for (int s = 0; s < steps; ++s) kept.push_back(s);
  } else {
    kept = {0, steps - 1};
  }
  append_image_group(num_subgoals_, kept);
  append_text(outcome_text(outcome));
  ++num_subgoals_;
  push_decision();
}

void HistoryBuilder::append_text(std::string_view text) {
  const size_t before = history_.ids.size();
  tokenizer_.encode_append(text, history_.ids);
  history_.media_locations.resize(history_.ids.size(), 0);
  if (history_.ids.size() == before) {
    throw std::invalid_argument("HistoryBuilder: empty text segment");
  }
}

// The group's first image is attached at the opening "|", each further image at its own
// "image" token; the first "image" token and the closing "|" carry none.
void HistoryBuilder::append_image_group(int subgoal, const std::vector<int>& steps) {
  auto& h = history_;
  h.ids.push_back(kBarId);
  h.media_locations.push_back(1);
  for (size_t i = 0; i < steps.size(); ++i) {
    h.ids.push_back(kImageId);
    h.media_locations.push_back(i == 0 ? 0 : 1);
    h.media.push_back(MediaRef{subgoal, steps[i]});
  }
  h.ids.push_back(kBarId);
  h.media_locations.push_back(0);
}

void HistoryBuilder::push_decision() {
  history_.decision_positions.push_back(static_cast<int32_t>(history_.ids.size()) - 1);
}

std::vector<int32_t> media_time(const std::vector<uint8_t>& media_locations) {
  std::vector<int32_t> tau(media_locations.size());
  int32_t seen = 0;
  for (size_t t = 0; t < media_locations.size(); ++t) {
    seen += media_locations[t] ? 1 : 0;
    tau[t] = seen;
  }
  return tau;
}

}  // namespace vlmhrl::agent
