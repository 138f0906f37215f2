// The serving API of the high-level policy: given an episode's history (goal, first
// observation, finished subgoals with their post-action observations and status), propose the
// next subgoal from the task's subgoal set.
//
// HighLevelAgent::propose() is stateless: it rebuilds the history view, encodes every image
// and runs one forward. It is const and uses per-call arenas, so any number of threads may call
// it concurrently on one agent; for a given (history, mode, greedy, seed) it returns the same
// answer (sampling uses our own generator seeded by `seed`).
//
// EpisodeCache is the incremental variant for one episode: it keeps the model's per-episode
// state (LM keys/values, encoded images) and, on each call, processes only the subgoals added
// since the previous call. Its answers equal the stateless call (up to float rounding in the
// probabilities; with BatchNorm on running statistics, the trainer's default, images are
// encoded independently of their batch). A history that does not extend the cached one (another
// goal, fewer subgoals, a changed record) is rebuilt from scratch, so the client's history
// stays the truth. One EpisodeCache must not be used by two threads at once.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "vlmhrl/agent/action_space.h"
#include "vlmhrl/agent/history.h"
#include "vlmhrl/agent/incremental_episode.h"
#include "vlmhrl/model/arena.h"
#include "vlmhrl/model/bpe_tokenizer.h"
#include "vlmhrl/model/flamingo/policy.h"

namespace vlmhrl::agent {

struct ProposalResult {
  int subgoal_id = 0;        // index into the task's subgoal set
  std::vector<float> probs;  // one per subgoal of the task
  float value = 0.0f;        // critic's value of the history
  float log_prob = 0.0f;     // log-probability of subgoal_id
  bool cache_hit = false;    // EpisodeCache only: the cached state was extended, not rebuilt
};

class HighLevelAgent {
 public:
  // subgoal_texts: the task's set in id order (see ActionSpace for how they map onto the
  // actor). Throws std::invalid_argument when the set does not fit the policy.
  HighLevelAgent(std::shared_ptr<const model::FlamingoPolicy> policy,
                 std::shared_ptr<const model::BpeTokenizer> tokenizer,
                 std::vector<std::string> subgoal_texts,
                 HistoryStyle style = HistoryStyle::kAuthor);

  // Throws std::invalid_argument for a malformed history (wrong observation sizes, a subgoal
  // without observations) and CapacityExceeded (capacity.h) for one that exceeds the model's
  // token or image capacity.
  ProposalResult propose(const EpisodeView& history, HistoryMode mode, bool greedy,
                         uint64_t seed) const;
  ProposalResult propose(const EpisodeRecord& history, HistoryMode mode, bool greedy,
                         uint64_t seed) const {
    return propose(history.view(policy_->config().image_bytes()), mode, greedy, seed);
  }
  // propose()'s forward without the choice: the actor row (logits and log-probabilities over
  // every actor output, the task's mask applied) and the value at the history's last decision,
  // in `arena`. `tokenized`, when given, receives the history as the model reads it.
  model::FlamingoOutputs forward(const EpisodeView& history, HistoryMode mode, model::Arena& arena,
                                 TokenizedHistory* tokenized = nullptr) const;

  const ActionSpace& actions() const { return actions_; }
  const std::vector<std::string>& subgoal_texts() const { return texts_; }
  const model::FlamingoPolicy& policy() const { return *policy_; }
  const model::BpeTokenizer& tokenizer() const { return *tokenizer_; }
  HistoryStyle style() const { return style_; }

  // Chooses from one row of actor log-probabilities (shared by both paths).
  ProposalResult choose(const float* logp_row, float value, bool greedy, uint64_t seed) const;

 private:
  std::shared_ptr<const model::FlamingoPolicy> policy_;
  std::shared_ptr<const model::BpeTokenizer> tokenizer_;
  std::vector<std::string> texts_;
  ActionSpace actions_;
  HistoryStyle style_;
};

class EpisodeCache {
 public:
  // The agent must outlive the cache.
  EpisodeCache(const HighLevelAgent& agent, HistoryMode mode);
  // `scratch` holds the call's temporaries: it belongs to the calling thread, not to the
  // episode, so a cache of many episodes keeps only their model state.
  ProposalResult propose(const EpisodeView& history, bool greedy, uint64_t seed,
                         model::Arena& scratch);
  ProposalResult propose(const EpisodeRecord& history, bool greedy, uint64_t seed,
                         model::Arena& scratch) {
    return propose(history.view(agent_.policy().config().image_bytes()), greedy, seed, scratch);
  }
  int cached_subgoals() const { return static_cast<int>(episode_.subgoals().size()); }
  // Bytes the cached state holds: the LM's and the images' keys/values and the history kept
  // to check that the next request extends it.
  size_t bytes() const { return episode_.bytes() + last_logp_.size() * sizeof(float); }

 private:
  const HighLevelAgent& agent_;
  IncrementalEpisode episode_;
  bool started_ = false;
  std::vector<float> last_logp_;  // the actor row at the last decision
  float last_value_ = 0.0f;
};

}  // namespace vlmhrl::agent
