#include "vlmhrl/agent/high_level_agent.h"

#include <cstring>
#include <stdexcept>
#include <string>

#include "vlmhrl/agent/capacity.h"
#include "vlmhrl/agent/rng.h"
#include "vlmhrl/agent/rollout.h"
#include "vlmhrl/agent/skill_executor.h"

namespace vlmhrl::agent {

namespace {

// The views hold pointers; their bytes are the policy's images (image_bytes each), which the
// caller checked (the server's observation_bytes.h).
void validate(const EpisodeView& h) {
  if (!h.initial_observation)
    throw std::invalid_argument("high-level agent: the history has no initial observation");
  for (size_t i = 0; i < h.subgoals.size(); ++i) {
    if (h.subgoals[i].observations.empty())
      throw std::invalid_argument("high-level agent: subgoal " + std::to_string(i) +
                                  " has no observations");
  }
}

}  // namespace

HighLevelAgent::HighLevelAgent(std::shared_ptr<const model::FlamingoPolicy> policy,
                               std::shared_ptr<const model::BpeTokenizer> tokenizer,
                               std::vector<std::string> subgoal_texts, HistoryStyle style)
    : policy_(std::move(policy)),
      tokenizer_(std::move(tokenizer)),
      texts_(std::move(subgoal_texts)),
      style_(style) {
  if (!policy_ || !tokenizer_)
    throw std::invalid_argument("high-level agent: policy and tokenizer are required");
  actions_ = ActionSpace(texts_, policy_->config().heads.num_actions);
}

ProposalResult HighLevelAgent::choose(const float* logp_row, float value, bool greedy,
                                      uint64_t seed) const {
  ProposalResult r;
  r.probs = actions_.subgoal_probs(logp_row);
  if (greedy) {
    r.subgoal_id = actions_.greedy_subgoal(logp_row);
  } else {
    AgentRng rng(seed);
    r.subgoal_id = actions_.sample_subgoal(logp_row, rng.uniform());
  }
  r.value = value;
  r.log_prob = logp_row[actions_.action(r.subgoal_id)];
  return r;
}

ProposalResult HighLevelAgent::propose(const EpisodeView& view, HistoryMode mode, bool greedy,
                                       uint64_t seed) const {
  // The temporaries belong to the calling thread, reused across calls (reset() keeps the
  // blocks): a served stateless proposal allocates nothing once warm.
  thread_local model::Arena arena;
  arena.reset();
  const model::FlamingoOutputs out = forward(view, mode, arena);
  return choose(out.logp.data, out.value.data[0], greedy, seed);
}

model::FlamingoOutputs HighLevelAgent::forward(const EpisodeView& view, HistoryMode mode,
                                               model::Arena& arena,
                                               TokenizedHistory* tokenized) const {
  const model::FlamingoConfig& mc = policy_->config();
  validate(view);
  HistoryBuilder b(*tokenizer_, mode, style_);
  b.start(view.goal);
  for (const SubgoalView& s : view.subgoals)
    b.add_subgoal(s.text, static_cast<int>(s.observations.size()), s.outcome);
  const TokenizedHistory& h = b.history();
  if (tokenized) *tokenized = h;
  check_capacity(mc, h);
  std::vector<uint8_t> images;
  gather_images(h.media, 0, h.media.size(), view.initial_observation, view.subgoals, images,
                mc.image_bytes());
  std::vector<int32_t> index(h.media.size());
  for (size_t m = 0; m < index.size(); ++m) index[m] = static_cast<int32_t>(m);
  model::FlamingoEncodePass enc;
  const model::TensorView latents = policy_->encode_images(enc, images, index, arena, false);
  const int32_t decision = h.decision_positions.back();
  model::FlamingoEpisode fe;
  fe.ids = h.ids;
  fe.media_locations = h.media_locations;
  fe.decision_positions = std::span<const int32_t>(&decision, 1);
  fe.action_mask = actions_.mask();
  model::FlamingoEpisodePass pass;
  return policy_->forward(pass, fe, latents, arena, false);
}

EpisodeCache::EpisodeCache(const HighLevelAgent& agent, HistoryMode mode)
    : agent_(agent), episode_(agent.policy(), agent.tokenizer(), mode, agent.style()) {}

ProposalResult EpisodeCache::propose(const EpisodeView& view, bool greedy, uint64_t seed,
                                     model::Arena& scratch) {
  validate(view);
  const int64_t bytes = agent_.policy().config().image_bytes();
  const std::vector<FinishedSubgoal>& done = episode_.subgoals();
  bool hit = started_ && view.goal == episode_.goal() &&
             std::memcmp(view.initial_observation, episode_.initial_observation().data(),
                         static_cast<size_t>(bytes)) == 0 &&
             view.subgoals.size() >= done.size();
  for (size_t i = 0; hit && i < done.size(); ++i) hit = done[i].same_as(view.subgoals[i], bytes);
  if (!hit) {
    episode_.start(std::string(view.goal), view.initial_observation);
    started_ = true;
  }
  for (size_t i = done.size(); i < view.subgoals.size(); ++i) episode_.add(view.subgoals[i]);
  if (episode_.pending()) {
    scratch.reset();
    const model::FlamingoOutputs out = episode_.decide(agent_.actions().mask(), scratch);
    last_logp_.assign(out.logp.data, out.logp.data + out.logp.numel());
    last_value_ = out.value.data[0];
  }
  ProposalResult r = agent_.choose(last_logp_.data(), last_value_, greedy, seed);
  r.cache_hit = hit;
  return r;
}

}  // namespace vlmhrl::agent
