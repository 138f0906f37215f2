#include "vlmhrl/server_app/flamingo_policy.h"

#include <filesystem>
#include <stdexcept>

#include "vlmhrl/agent/capacity.h"
#include "vlmhrl/agent/model_api.h"
#include "vlmhrl/agent/trainer.h"
#include "vlmhrl/base/atomic_file.h"
#include "vlmhrl/server_app/observation_bytes.h"
#include "vlmhrl/server_app/subgoal_text.h"

namespace vlmhrl::server_app {

struct FlamingoSubgoalPolicy::Entry {
  Entry(const agent::HighLevelAgent& a, agent::HistoryMode m) : agent(&a), mode(m), cache(a, m) {}
  const agent::HighLevelAgent* agent;
  agent::HistoryMode mode;
  std::mutex mu;  // one thread at a time uses `cache`
  agent::EpisodeCache cache;
  std::chrono::steady_clock::time_point last_used = std::chrono::steady_clock::now();
  std::size_t bytes = 0;  // as last accounted (under cache_mu_)
};

namespace {

agent::HistoryMode to_agent(server::HistoryMode m) {
  return m == server::HistoryMode::kAbstract ? agent::HistoryMode::kAbstract
                                             : agent::HistoryMode::kFull;
}

agent::SubgoalOutcome to_agent(server::SubgoalStatus s) {
  switch (s) {
    case server::SubgoalStatus::kSuccess:
      return agent::SubgoalOutcome::kSuccess;
    case server::SubgoalStatus::kFailure:
      return agent::SubgoalOutcome::kFailure;
    case server::SubgoalStatus::kInProgress:
      break;
  }
  return agent::SubgoalOutcome::kInProgress;
}

// The model's view of a validated history, over the request's own bytes (nothing is copied);
// throws std::invalid_argument for what the model cannot read (observations of the wrong
// kind or size, a subgoal without observations). An abstract history reads only each subgoal's
// first and last observation, so only those are viewed (the same view as a client that sends only
// those two). The view lives as long as `h`.
agent::EpisodeView to_view(const server::EpisodeHistory& h, agent::HistoryMode mode,
                           const agent::FlamingoConfig& mc) {
  const auto bytes = [&mc](const server::Observation& o, const std::string& where) {
    return observation_bytes(o, mc, where);
  };
  agent::EpisodeView v;
  v.goal = h.goal;
  v.initial_observation = bytes(h.initial_observation, "history.initial_observation");
  v.subgoals.reserve(h.subgoals.size());
  for (std::size_t i = 0; i < h.subgoals.size(); ++i) {
    const server::SubgoalRecord& r = h.subgoals[i];
    const std::string where = "history.subgoals[" + std::to_string(i) + "]";
    if (r.observations.empty()) {
      throw std::invalid_argument(where + ".observations: the model needs at least one");
    }
    agent::SubgoalView s{r.subgoal_text, {}, to_agent(r.status)};
    if (mode == agent::HistoryMode::kAbstract) {
      s.observations.push_back(bytes(r.observations.front(), where + ".observations"));
      if (r.observations.size() > 1)
        s.observations.push_back(bytes(r.observations.back(), where + ".observations"));
    } else {
      s.observations.reserve(r.observations.size());
      for (const server::Observation& o : r.observations)
        s.observations.push_back(bytes(o, where + ".observations"));
    }
    v.subgoals.push_back(std::move(s));
  }
  return v;
}

std::string task_key(const server::TaskSpec& task) {
  std::string key;
  for (const server::SubgoalSpec& s : task.subgoals) {
    key += s.text;
    key += '\n';
  }
  return key;
}

server::LmMode to_server(agent::LmMode m) {
  switch (m) {
    case agent::LmMode::kTuneAll:
      return server::LmMode::kTuneAll;
    case agent::LmMode::kFrozenAll:
      return server::LmMode::kFrozenAll;
    case agent::LmMode::kRandomInit:
      break;
  }
  return server::LmMode::kRandomInit;
}

}  // namespace

FlamingoSubgoalPolicy::FlamingoSubgoalPolicy(std::shared_ptr<const agent::FlamingoPolicy> policy,
                                             std::shared_ptr<const agent::BpeTokenizer> tokenizer,
                                             std::uint64_t version, std::string preset,
                                             std::string origin, EpisodeCacheOptions cache)
    : policy_(std::move(policy)),
      tokenizer_(std::move(tokenizer)),
      version_(version),
      preset_(std::move(preset)),
      origin_(std::move(origin)),
      cache_options_(cache) {
  if (!policy_ || !tokenizer_) {
    throw std::invalid_argument("flamingo policy: a model and a tokenizer are required");
  }
}

std::string FlamingoSubgoalPolicy::describe() const {
  return "flamingo " + preset_ + " (" + origin_ + ", version " + std::to_string(version_) + ")";
}

server::ObservationSpec FlamingoSubgoalPolicy::observations() const {
  return observation_spec(policy_->config());
}

server::ModelSummary FlamingoSubgoalPolicy::model() const {
  const agent::FlamingoConfig& c = policy_->config();
  server::ModelSummary m;
  m.preset = preset_;
  m.parameters = static_cast<std::uint64_t>(policy_->num_parameters(""));
  m.lm_mode = to_server(c.lm_mode);
  m.max_images = static_cast<std::uint32_t>(c.resampler.num_media_embeds);
  m.max_tokens = static_cast<std::uint32_t>(c.lm.n_positions);
  return m;
}

bool FlamingoSubgoalPolicy::save_weights(const std::string& path) const {
  base::replace_file_atomically(path, [&](const std::filesystem::path& tmp) {
    policy_->save(tmp, {{"origin", origin_}, {"policy_version", std::to_string(version_)}});
  });
  return true;
}

const agent::HighLevelAgent& FlamingoSubgoalPolicy::agent_for(const server::TaskSpec& task) const {
  const std::string key = task_key(task);
  std::lock_guard lock(agents_mu_);
  auto it = agents_.find(key);
  if (it != agents_.end()) return *it->second;
  std::vector<std::string> texts;
  for (const server::SubgoalSpec& s : task.subgoals) texts.push_back(s.text);
  auto agent = std::make_unique<agent::HighLevelAgent>(policy_, tokenizer_, std::move(texts));
  return *agents_.emplace(key, std::move(agent)).first->second;
}

void FlamingoSubgoalPolicy::drop_tail(std::uint64_t& counter) const {
  auto it = cache_.find(lru_.back());
  stats_.bytes -= it->second.first->bytes;
  cache_.erase(it);
  lru_.pop_back();
  ++counter;
}

std::shared_ptr<FlamingoSubgoalPolicy::Entry> FlamingoSubgoalPolicy::entry_for(
    const std::string& key, const agent::HighLevelAgent& agent, agent::HistoryMode mode) const {
  if (cache_options_.max_bytes == 0) return nullptr;
  const auto now = std::chrono::steady_clock::now();
  // An entry dropped here can serve the new episode when nobody else holds it and it was
  // built for the same subgoal set and mode: its buffers are then reused instead of allocated
  // and touched again. Its first answer rebuilds from the new history, since that does not
  // extend the old one.
  std::shared_ptr<Entry> recycled;
  auto take_tail = [&](std::uint64_t& counter) {
    std::shared_ptr<Entry> e = cache_.at(lru_.back()).first;
    drop_tail(counter);
    if (!recycled && e.use_count() == 1 && e->agent == &agent && e->mode == mode) {
      recycled = std::move(e);
    }
  };
  auto insert = [&](std::shared_ptr<Entry> entry) {
    entry->last_used = now;
    stats_.bytes += entry->bytes;
    lru_.push_front(key);
    cache_.emplace(key, std::make_pair(entry, lru_.begin()));
    stats_.entries = cache_.size();
    return entry;
  };
  auto full = [&] {
    return cache_options_.max_episodes != 0 && cache_.size() >= cache_options_.max_episodes;
  };
  {
    std::lock_guard lock(cache_mu_);
    // Expire idle entries from the least recently used end.
    while (!lru_.empty() &&
           now - cache_.at(lru_.back()).first->last_used >= cache_options_.idle_timeout) {
      take_tail(stats_.expired);
    }
    auto it = cache_.find(key);
    if (it != cache_.end()) {
      lru_.splice(lru_.begin(), lru_, it->second.second);
      it->second.first->last_used = now;
      return it->second.first;
    }
    while (full() && !lru_.empty()) take_tail(stats_.evicted);
    if (recycled) {
      ++stats_.recycled;
      return insert(std::move(recycled));
    }
  }
  // A new entry, allocated outside the lock so other episodes are not held up.
  auto fresh = std::make_shared<Entry>(agent, mode);
  std::lock_guard lock(cache_mu_);
  auto it = cache_.find(key);
  if (it != cache_.end()) return it->second.first;  // another thread was quicker
  while (full() && !lru_.empty()) drop_tail(stats_.evicted);
  return insert(std::move(fresh));
}

void FlamingoSubgoalPolicy::account(const std::string& key,
                                    const std::shared_ptr<Entry>& entry) const {
  const std::size_t now_bytes = entry->cache.bytes();  // caller holds entry->mu
  std::lock_guard lock(cache_mu_);
  auto it = cache_.find(key);
  if (it == cache_.end() || it->second.first != entry) return;  // dropped meanwhile
  stats_.bytes = stats_.bytes - entry->bytes + now_bytes;
  entry->bytes = now_bytes;
  while (stats_.bytes > cache_options_.max_bytes && !lru_.empty() && lru_.back() != key) {
    drop_tail(stats_.evicted);
  }
  stats_.entries = cache_.size();
}

void FlamingoSubgoalPolicy::drop_entry(const std::string& key) const {
  std::lock_guard lock(cache_mu_);
  auto it = cache_.find(key);
  if (it == cache_.end()) return;
  stats_.bytes -= it->second.first->bytes;
  lru_.erase(it->second.second);
  cache_.erase(it);
  stats_.entries = cache_.size();
}

void FlamingoSubgoalPolicy::end_episode(const std::string& episode_key) const {
  // An episode's entries (one per history mode and subgoal set) share the key's prefix.
  const std::string prefix = episode_key + '\0';
  std::lock_guard lock(cache_mu_);
  for (auto it = cache_.lower_bound(prefix);
       it != cache_.end() && it->first.compare(0, prefix.size(), prefix) == 0;) {
    stats_.bytes -= it->second.first->bytes;
    lru_.erase(it->second.second);
    it = cache_.erase(it);
    ++stats_.ended;
  }
  stats_.entries = cache_.size();
}

CacheStats FlamingoSubgoalPolicy::cache_stats() const {
  std::lock_guard lock(cache_mu_);
  CacheStats s = stats_;
  s.entries = cache_.size();
  return s;
}

server::Proposal FlamingoSubgoalPolicy::propose_one(const server::ProposalQuery& q) const {
  server::Proposal p;
  p.policy_version = version_;
  agent::ProposalResult r;
  try {
    const agent::HistoryMode mode = to_agent(q.history_mode);
    const agent::EpisodeView view = to_view(q.history, mode, policy_->config());
    const agent::HighLevelAgent& agent = agent_for(*q.task);
    // One entry per (episode, history mode, subgoal set): the cached state depends on all
    // three. The entry belongs to this policy instance, so a newly published version starts
    // with an empty cache.
    const std::string key = q.episode_key + '\0' + (mode == agent::HistoryMode::kFull ? 'F' : 'A') +
                            '\0' + task_key(*q.task);
    std::shared_ptr<Entry> entry = q.episode_key.empty() ? nullptr : entry_for(key, agent, mode);
    std::unique_lock<std::mutex> lock;
    if (entry) lock = std::unique_lock<std::mutex>(entry->mu, std::try_to_lock);
    if (entry && lock.owns_lock()) {
      // Temporaries belong to the serving thread: entries keep only their model state.
      thread_local agent::Arena scratch;
      try {
        r = entry->cache.propose(view, q.greedy, q.seed, scratch);
      } catch (...) {
        lock.unlock();
        drop_entry(key);  // its state may be half-extended
        throw;
      }
      account(key, entry);
      std::lock_guard slock(cache_mu_);
      ++(r.cache_hit ? stats_.hits : stats_.misses);
    } else {
      // No cache, or another thread is extending this episode's state right now (two
      // concurrent requests for one episode): the stateless path gives the same answer.
      r = agent.propose(view, mode, q.greedy, q.seed);
      r.cache_hit = false;
      std::lock_guard slock(cache_mu_);
      ++stats_.bypassed;
    }
  } catch (const agent::CapacityExceeded& e) {
    p.rejected = e.what();
    p.capacity = {e.resource(), e.needed(), e.limit()};
    return p;
  } catch (const std::invalid_argument& e) {
    p.rejected = e.what();
    return p;
  }
  const server::SubgoalSpec& chosen = q.task->subgoals.at(static_cast<std::size_t>(r.subgoal_id));
  p.subgoal_id = static_cast<std::uint32_t>(r.subgoal_id);
  p.text = subgoal_text_in_episode(chosen, q.history);
  p.skill = chosen.skill;
  p.value = r.value;
  p.log_prob = r.log_prob;
  p.probs = std::move(r.probs);
  p.cache_hit = r.cache_hit;
  return p;
}

std::vector<server::Proposal> FlamingoSubgoalPolicy::propose_batch(
    const std::vector<server::ProposalQuery>& queries) const {
  std::vector<server::Proposal> out;
  out.reserve(queries.size());
  for (const server::ProposalQuery& q : queries) out.push_back(propose_one(q));
  return out;
}

std::shared_ptr<const agent::FlamingoPolicy> make_untrained_flamingo(const std::string& preset,
                                                                     std::uint64_t seed) {
  agent::HrlTrainConfig c;
  c.lm_preset = preset;
  return std::shared_ptr<const agent::FlamingoPolicy>(
      agent::FlamingoPolicy::create(agent::hrl_model_config(c), "", seed));
}

std::shared_ptr<const agent::BpeTokenizer> load_tokenizer(const std::string& assets_dir) {
  return std::make_shared<const agent::BpeTokenizer>(
      assets_dir.empty() ? agent::BpeTokenizer::from_default_dir()
                         : agent::BpeTokenizer::from_dir(assets_dir));
}

}  // namespace vlmhrl::server_app
