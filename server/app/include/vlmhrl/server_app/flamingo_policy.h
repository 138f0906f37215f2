// The glue between the generic server and the high-level model: a SubgoalPolicy backed by
// agent::HighLevelAgent (the Flamingo actor-critic of model/), with a bounded, expiring
// per-episode cache of the model's state (agent::EpisodeCache).
//
// This is the only place where the server's plain structs meet the model: the generic server
// library (server/src) knows nothing of tensors, the model nothing of gRPC.
//
// Purity: an answer is a function of (task, history, history mode, greedy, seed) and the
// version. The cache only makes the same answer faster: it extends the cached LM keys/values
// and image latents with the new subgoals, and rebuilds from the history whenever the history
// does not extend the cached one. Incremental and full recomputation agree up to float
// rounding (see high_level_agent.h); the tests check equal choices and probabilities within
// 1e-5.
#pragma once

#include <chrono>
#include <cstdint>
#include <list>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "vlmhrl/agent/high_level_agent.h"
#include "vlmhrl/agent/model_api.h"
#include "vlmhrl/server/policy.h"

namespace vlmhrl::server_app {

struct EpisodeCacheOptions {
  // What the entries may hold together; the least recently used go first. 0: no cache (every
  // call recomputes the whole history). An abstract-history episode of 16 subgoals of `small`
  // holds about 2.3 MiB, so the default keeps more than 256 such episodes.
  std::size_t max_bytes = std::size_t{640} << 20;
  std::size_t max_episodes = 0;  // 0: no bound on the count
  std::chrono::milliseconds idle_timeout{std::chrono::seconds(600)};
};

using CacheStats = server::PolicyCacheStats;

class FlamingoSubgoalPolicy final : public server::SubgoalPolicy {
 public:
  // preset: "small" or "distilgpt2" (for describe() and model()).
  FlamingoSubgoalPolicy(std::shared_ptr<const agent::FlamingoPolicy> policy,
                        std::shared_ptr<const agent::BpeTokenizer> tokenizer, std::uint64_t version,
                        std::string preset, std::string origin, EpisodeCacheOptions cache = {});

  std::vector<server::Proposal> propose_batch(
      const std::vector<server::ProposalQuery>& queries) const override;
  std::uint64_t version() const override { return version_; }
  std::string describe() const override;
  server::ModelSummary model() const override;
  // Symbolic grids (the vision encoder embeds the 7x7x3 view), or RGB images of exactly the
  // policy's side for a policy trained on pixels (observation_bytes.h).
  server::ObservationSpec observations() const override;

  CacheStats cache_stats() const override;
  void end_episode(const std::string& episode_key) const override;
  bool save_weights(const std::string& path) const override;
  const agent::FlamingoPolicy& flamingo() const { return *policy_; }

 private:
  struct Entry;
  server::Proposal propose_one(const server::ProposalQuery& q) const;
  // The agent for a task's subgoal set (built once per distinct set).
  const agent::HighLevelAgent& agent_for(const server::TaskSpec& task) const;
  // The cache entry of an episode, created if absent; null when the cache is off.
  std::shared_ptr<Entry> entry_for(const std::string& key, const agent::HighLevelAgent& agent,
                                   agent::HistoryMode mode) const;
  void drop_entry(const std::string& key) const;
  // Records what `entry` holds now and evicts from the least recently used end while the
  // entries hold more than the budget (never `entry` itself).
  void account(const std::string& key, const std::shared_ptr<Entry>& entry) const;
  void drop_tail(std::uint64_t& counter) const;  // caller holds cache_mu_

  std::shared_ptr<const agent::FlamingoPolicy> policy_;
  std::shared_ptr<const agent::BpeTokenizer> tokenizer_;
  std::uint64_t version_;
  std::string preset_, origin_;
  EpisodeCacheOptions cache_options_;

  mutable std::mutex agents_mu_;
  mutable std::map<std::string, std::unique_ptr<agent::HighLevelAgent>> agents_;

  mutable std::mutex cache_mu_;
  mutable std::list<std::string> lru_;  // most recently used first
  mutable std::map<std::string, std::pair<std::shared_ptr<Entry>, std::list<std::string>::iterator>>
      cache_;
  mutable CacheStats stats_;  // stats_.bytes: what the entries in cache_ hold
};

// A fresh (untrained, seeded) model of a preset, as `vlmhrl-train hrl` starts it.
std::shared_ptr<const agent::FlamingoPolicy> make_untrained_flamingo(const std::string& preset,
                                                                     std::uint64_t seed);

// The GPT-2 tokenizer from `assets_dir` (empty: the build's model/assets/gpt2).
std::shared_ptr<const agent::BpeTokenizer> load_tokenizer(const std::string& assets_dir);

}  // namespace vlmhrl::server_app
