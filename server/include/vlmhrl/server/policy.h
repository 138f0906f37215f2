// The high-level policy seam: what the server needs from a subgoal-proposing policy.
//
// Implementations (the Flamingo actor-critic from agent/ and model/, the uniform baseline
// here) see only validated plain structs; no gRPC, no tensors cross this header.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "vlmhrl/server/types.h"

namespace vlmhrl::server {

// One proposal request, as the policy sees it.
struct ProposalQuery {
  std::shared_ptr<const TaskSpec> task;  // never null; the set to choose from
  EpisodeHistory history;                // validated; history.subgoals.size() == subgoal_seq
  HistoryMode history_mode = HistoryMode::kFull;
  bool greedy = false;     // choose the most probable subgoal instead of sampling
  std::uint64_t seed = 0;  // never 0 here: the server derives one when the request has none
  // Identifies the episode for caches only; an answer must not depend on it.
  std::string episode_key;
};

// The text a subgoal of a task runs as given the episode so far (server.h's
// ServerComponents::subgoal_text).
using SubgoalTextResolver =
    std::function<std::string(const SubgoalSpec& subgoal, const EpisodeHistory& history)>;

// A history longer than the model reads: what ran out ("tokens" or "images"; empty: not a
// capacity refusal), what the history holds and what the model reads.
struct CapacityShortfall {
  std::string resource;
  std::uint64_t needed = 0;
  std::uint64_t limit = 0;
};

// The policy's answer to one query.
struct Proposal {
  std::uint32_t subgoal_id = 0;  // index into query.task->subgoals
  std::string text;       // the text to run it as; empty: the server's resolver or the set's text
  std::string skill;      // empty: the subgoal set's
  float value = 0.0F;     // critic's value of the history
  float log_prob = 0.0F;  // log-probability of subgoal_id
  std::vector<float> probs;  // one per subgoal of the task, summing to 1
  std::uint64_t policy_version = 0;
  bool cache_hit = false;
  // Non-empty: this one query cannot be served (e.g. its history holds images a symbolic
  // model cannot read, or exceeds the model's token or image capacity). The server answers
  // it INVALID_ARGUMENT with this message, or OUT_OF_RANGE when `capacity` says what ran
  // out; the batch's other answers stand.
  std::string rejected;
  CapacityShortfall capacity;
};

// A policy's per-episode cache since this policy instance was published (zero: no cache).
struct PolicyCacheStats {
  std::uint64_t hits = 0;      // answers that extended a cached state
  std::uint64_t misses = 0;    // answers that (re)built a cached state
  std::uint64_t bypassed = 0;  // answers computed without the cache (busy entry or no cache)
  std::uint64_t evicted = 0;   // entries dropped for the byte (or entry) bound
  std::uint64_t expired = 0;   // entries dropped after the idle timeout
  std::uint64_t ended = 0;     // entries dropped when their episode's final report arrived
  std::uint64_t recycled = 0;  // dropped entries whose model state a new episode reuses
  std::size_t entries = 0;
  std::size_t bytes = 0;  // what the entries hold
};

// What GetServerInfo reports about the model behind a policy (zero/empty: not applicable).
struct ModelSummary {
  std::string preset;  // "small" or "distilgpt2"
  std::uint64_t parameters = 0;
  LmMode lm_mode = LmMode::kRandomInit;
  std::uint32_t max_images = 0;  // 0: the server's max_observations applies
  std::uint32_t max_tokens = 0;
};

// What a policy reads (GetServerInfo's ObservationSpec): symbolic grids, images (at
// width x height, or any size when 0), or both.
struct ObservationSpec {
  bool symbolic = true;
  bool images = true;
  std::uint32_t image_width = 0;
  std::uint32_t image_height = 0;
};

// A high-level policy. Immutable once published: the server shares one instance between
// threads and swaps in a new instance (load, validate, swap) instead of mutating it, so
// every method must be safe to call concurrently.
class SubgoalPolicy {
 public:
  virtual ~SubgoalPolicy() = default;

  // Answers a batch of queries (from different episodes, possibly different tasks), one
  // Proposal per query in the same order. Must be a pure function of (query.task,
  // query.history, query.history_mode, query.greedy, query.seed) and version(). A query the
  // policy cannot serve is marked with Proposal::rejected; throwing std::exception is for
  // real failures, and the server answers the whole batch INTERNAL.
  virtual std::vector<Proposal> propose_batch(const std::vector<ProposalQuery>& queries) const = 0;

  // Version stamped on every answer; strictly increases with each published policy.
  virtual std::uint64_t version() const = 0;

  // Short human-readable description, e.g. "uniform-random baseline" (logs).
  virtual std::string describe() const = 0;

  // The model behind it; the default describes no model (a baseline).
  virtual ModelSummary model() const { return {}; }

  // The observations it reads; the default reads anything (a baseline that ignores them).
  virtual ObservationSpec observations() const { return {}; }

  // Its per-episode cache (metrics); the default has none.
  virtual PolicyCacheStats cache_stats() const { return {}; }
  // The episode (ProposalQuery::episode_key) has ended with its final report: whatever the
  // policy keeps for it can go. A later query under the same key is answered as a new one.
  virtual void end_episode(const std::string& /*episode_key*/) const {}

  // Writes the weights a training job can start from to `path` (atomically), so a job that
  // learns from this policy's own experience (source REPORTED) starts from exactly the policy
  // that played it. Returns false when there are none to write (a baseline).
  virtual bool save_weights(const std::string& path) const {
    (void)path;
    return false;
  }
};

using PolicyPtr = std::shared_ptr<const SubgoalPolicy>;

}  // namespace vlmhrl::server
