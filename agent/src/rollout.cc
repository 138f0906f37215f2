#include "vlmhrl/agent/rollout.h"

#include <algorithm>
#include <stdexcept>
#include <string>

namespace vlmhrl::agent {

void gather_images(const std::vector<MediaRef>& media, size_t begin, size_t end,
                   const uint8_t* initial_observation,
                   const std::vector<const uint8_t*>& subgoal_observations,
                   std::vector<uint8_t>& out) {
  for (size_t m = begin; m < end; ++m) {
    const MediaRef& ref = media[m];
    const uint8_t* src = nullptr;
    if (ref.subgoal < 0) {
      src = initial_observation;
    } else {
      if (static_cast<size_t>(ref.subgoal) >= subgoal_observations.size())
        throw std::invalid_argument(
            "gather_images: image of subgoal " + std::to_string(ref.subgoal) + " but only " +
            std::to_string(subgoal_observations.size()) + " subgoals have observations");
      src = subgoal_observations[static_cast<size_t>(ref.subgoal)] +
            static_cast<size_t>(ref.step) * kObservationBytes;
    }
    out.insert(out.end(), src, src + kObservationBytes);
  }
}

namespace {

// Upper bounds on what one more subgoal adds to the history: its text (at most ~12 tokens for
// the longest DropNextTo text, plus "!"), the image group and the status.
constexpr int64_t kMaxSubgoalTextTokens = 24;
constexpr int64_t kMaxStatusTokens = 6;

}  // namespace

HrlEpisode collect_episode(model::FlamingoPolicy& policy, const model::BpeTokenizer& tokenizer,
                           const env::Level& level, uint64_t env_seed, const ActionSpace& actions,
                           SkillExecutor& executor, const RolloutConfig& config, AgentRng* rng,
                           model::Arena& arena) {
  const model::FlamingoConfig& mc = policy.config();
  if (mc.image_bytes() != kObservationBytes)
    throw std::invalid_argument("collect_episode: the policy reads " +
                                std::to_string(mc.image_bytes()) +
                                "-byte images; the HRL loop feeds 147-byte symbolic views");
  const auto& set = level.subgoals();
  if (static_cast<int>(set.size()) != actions.num_subgoals())
    throw std::invalid_argument("collect_episode: level " + std::string(level.name()) + " has " +
                                std::to_string(set.size()) + " subgoals, the action space " +
                                std::to_string(actions.num_subgoals()));
  env::Env env;
  level.reset(env, env_seed);
  HrlEpisode ep;
  ep.env_seed = env_seed;
  ep.goal = env.mission();
  HistoryBuilder builder(tokenizer, config.history_mode, config.history_style);
  builder.start(ep.goal);
  std::vector<uint8_t> obs0(kObservationBytes);
  env.observe(obs0.data());
  std::vector<std::vector<uint8_t>> sub_obs;
  std::vector<const uint8_t*> sub_ptrs;

  const int64_t max_tokens = mc.lm.n_positions;
  const int64_t max_media = mc.resampler.num_media_embeds;
  const bool abstract = config.history_mode == HistoryMode::kAbstract;
  model::FlamingoEpisodeState state = policy.make_state(max_tokens, max_media);
  size_t tokens_done = 0, media_done = 0;
  std::vector<uint8_t> new_images;
  int previous_id = -1;
  while (true) {
    const TokenizedHistory& h = builder.history();
    const int64_t T = static_cast<int64_t>(h.ids.size());
    const int64_t M = static_cast<int64_t>(h.media.size());
    // The next subgoal adds one image per primitive step it runs (full) or two (abstract); it
    // runs at most the budget and never past the episode's step limit, so a capacity of
    // 1 + max_steps images holds every full history.
    const int64_t steps_left = std::max(1, env.max_steps() - env.step_count());
    const int64_t group_media = abstract ? 2 : std::min<int64_t>(config.skill_budget, steps_left);
    const int64_t group_tokens = 2 + group_media;
    if (T + kMaxSubgoalTextTokens + group_tokens + kMaxStatusTokens > max_tokens ||
        M + group_media > max_media) {
      ep.truncated = true;  // the final history must fit the update forward
      break;
    }
    new_images.clear();
    gather_images(h.media, media_done, h.media.size(), obs0.data(), sub_ptrs, new_images);
    arena.reset();
    const model::FlamingoOutputs out = policy.extend(
        state, new_images, std::span<const int32_t>(h.ids).subspan(tokens_done),
        std::span<const uint8_t>(h.media_locations).subspan(tokens_done), actions.mask(), arena);
    tokens_done = h.ids.size();
    media_done = h.media.size();
    const int choice = rng ? actions.sample_subgoal(out.logp.data, rng->uniform())
                           : actions.greedy_subgoal(out.logp.data);
    const int action = actions.action(choice);
    ep.subgoals.push_back(choice);
    ep.actions.push_back(action);
    ep.logp_old.push_back(out.logp.data[action]);
    ep.value_old.push_back(out.value.data[0]);

    const env::Subgoal& sg = set[static_cast<size_t>(choice)];
    SubgoalRun run = run_subgoal(env, sg, previous_id, executor, config.skill_budget);
    previous_id = sg.id;
    ep.rewards.push_back(config.reward_scale * static_cast<float>(run.last_reward));
    ep.raw_return += run.last_reward;
    ep.steps.push_back(run.steps);
    ep.outcomes.push_back(run.outcome);
    ep.frames += run.steps;
    sub_obs.push_back(std::move(run.observations));
    sub_ptrs.clear();
    for (const auto& o : sub_obs) sub_ptrs.push_back(o.data());
    builder.add_subgoal(run.text, run.steps, run.outcome);
    if (run.episode_done) break;
  }
  ep.success = ep.raw_return > 0.0;
  if (ep.truncated && ep.subgoals.empty())
    throw std::runtime_error("collect_episode: the prefix alone exceeds the model's capacity");
  ep.history = builder.history();
  gather_images(ep.history.media, 0, ep.history.media.size(), obs0.data(), sub_ptrs, ep.images);
  return ep;
}

}  // namespace vlmhrl::agent
