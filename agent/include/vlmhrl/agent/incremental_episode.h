// One episode's history as the model reads it, grown subgoal by subgoal: the history's
// records, its tokens and images, and the policy's per-episode state over them (LM keys and
// values, encoded images). Serving (EpisodeCache) and training (collect_episode) both make
// their proposals through it: one incremental loop, one capacity account, buffers kept from
// one decision to the next.
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "vlmhrl/agent/history.h"
#include "vlmhrl/model/arena.h"
#include "vlmhrl/model/bpe_tokenizer.h"
#include "vlmhrl/model/flamingo/policy.h"

namespace vlmhrl::agent {

// A finished subgoal as the model reads it, over bytes its caller owns (a served request's
// observations are viewed, not copied): the executed text (DropNextTo names the carried
// object), one pointer per post-action observation (an image of the policy's kind: 147
// symbolic bytes, or S x S x 3 RGB bytes; an abstract history needs only the first and the
// last), the outcome. "image_bytes" below is that size (FlamingoConfig::image_bytes).
struct SubgoalView {
  std::string_view text;
  std::vector<const uint8_t*> observations;
  SubgoalOutcome outcome = SubgoalOutcome::kInProgress;
};

// An episode's history as the model reads it: the goal, the first observation (147 bytes)
// and the finished subgoals, all viewing the caller's bytes.
struct EpisodeView {
  std::string_view goal;
  const uint8_t* initial_observation = nullptr;
  std::vector<SubgoalView> subgoals;
};

// The same records owning their bytes: what a cache keeps and what tools and tests build.
struct FinishedSubgoal {
  std::string text;
  std::vector<uint8_t> observations;  // steps * image_bytes, the post-action observations
  SubgoalOutcome outcome = SubgoalOutcome::kInProgress;
  bool operator==(const FinishedSubgoal&) const = default;
  // The bytes copied out of a view, and whether this record holds exactly the view's.
  static FinishedSubgoal of(const SubgoalView& v, int64_t image_bytes = kObservationBytes);
  bool same_as(const SubgoalView& v, int64_t image_bytes = kObservationBytes) const;
  SubgoalView view(int64_t image_bytes = kObservationBytes) const;
};

struct EpisodeRecord {
  std::string goal;
  std::vector<uint8_t> initial_observation;  // image_bytes
  std::vector<FinishedSubgoal> subgoals;
  // Throws std::invalid_argument for observations that are not image_bytes each.
  EpisodeView view(int64_t image_bytes = kObservationBytes) const;
};

// Primitive steps of a finished subgoal: one post-action observation each.
int steps_of(const FinishedSubgoal& s, int64_t image_bytes = kObservationBytes);

// The images of a history in attachment order: o_0, then each subgoal's selected
// post-action observations (MediaRef), appended to `out`.
void gather_images(const std::vector<MediaRef>& media, size_t begin, size_t end,
                   const uint8_t* initial_observation, std::span<const SubgoalView> subgoals,
                   std::vector<uint8_t>& out, int64_t image_bytes = kObservationBytes);

// What the model can still take after a history: its token and image capacity minus what the
// history holds (negative when the history is beyond it).
struct Room {
  int64_t tokens = 0, images = 0;
};

class IncrementalEpisode {
 public:
  // The policy and tokenizer must outlive the episode.
  IncrementalEpisode(const model::FlamingoPolicy& policy, const model::BpeTokenizer& tokenizer,
                     HistoryMode mode, HistoryStyle style);

  // Forgets everything and starts the history with the goal and the first observation
  // (image_bytes of the policy, copied). Observations are the policy's images throughout.
  void start(std::string goal, const uint8_t* initial_observation);
  // Appends a finished subgoal to the history (the model reads it at the next decision).
  void add(FinishedSubgoal subgoal);
  void add(const SubgoalView& subgoal) { add(FinishedSubgoal::of(subgoal, image_bytes_)); }
  // The decision after everything added so far: runs only the tokens and images added since
  // the previous decision through the model. The outputs (the actor row with `action_mask`
  // applied, and the value) live in `arena`. Throws CapacityExceeded (capacity.h) when the
  // history holds more than the model reads.
  model::FlamingoOutputs decide(std::span<const uint8_t> action_mask, model::Arena& arena);

  // Whether tokens were added since the last decision (a decision is due).
  bool pending() const { return history().ids.size() > tokens_done_; }
  Room room() const;
  const TokenizedHistory& history() const { return builder_.history(); }
  const std::string& goal() const { return goal_; }
  const std::vector<uint8_t>& initial_observation() const { return initial_; }
  const std::vector<FinishedSubgoal>& subgoals() const { return records_; }
  // Every image of the history in attachment order (what a training update reads).
  void all_images(std::vector<uint8_t>& out) const;
  // Bytes held: the model state, the records and the tokenized history.
  size_t bytes() const;

 private:
  void refresh_views();

  const model::FlamingoPolicy& policy_;
  int64_t image_bytes_;
  HistoryBuilder builder_;
  model::FlamingoEpisodeState state_;
  std::string goal_;
  std::vector<uint8_t> initial_;
  std::vector<FinishedSubgoal> records_;
  size_t tokens_done_ = 0, media_done_ = 0;
  // Reused across decisions.
  std::vector<SubgoalView> views_;  // of records_, for gathering images
  std::vector<uint8_t> new_images_;
};

}  // namespace vlmhrl::agent
