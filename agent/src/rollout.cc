#include "vlmhrl/agent/rollout.h"

#include <algorithm>
#include <stdexcept>
#include <string>

#include "vlmhrl/agent/observation_images.h"

namespace vlmhrl::agent {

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
  // The policy sees its images of the observations (RGB renderings for an RGB policy).
  const ObservationImages images(policy.config());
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
  std::vector<uint8_t> obs0(kObservationBytes);
  env.observe(obs0.data());
  IncrementalEpisode episode(policy, tokenizer, config.history_mode, config.history_style);
  episode.start(ep.goal, images.of(obs0).data());
  const bool abstract = config.history_mode == HistoryMode::kAbstract;
  int previous_id = -1;
  while (true) {
    // A decision is made only when the subgoal it leads to still fits: the final history must
    // fit the update's forward. The next subgoal adds one image per primitive step it runs
    // (full) or two (abstract); it runs at most the budget and never past the episode's step
    // limit, so a capacity of 1 + max_steps images holds every full history.
    const int64_t steps_left = std::max(1, env.max_steps() - env.step_count());
    const int64_t group_media = abstract ? 2 : std::min<int64_t>(config.skill_budget, steps_left);
    const int64_t group_tokens = 2 + group_media;
    const Room room = episode.room();
    if (room.tokens < kMaxSubgoalTextTokens + group_tokens + kMaxStatusTokens ||
        room.images < group_media) {
      ep.truncated = true;
      break;
    }
    arena.reset();
    const model::FlamingoOutputs out = episode.decide(actions.mask(), arena);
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
    // A symbolic policy reads the observations themselves: no copy.
    episode.add({std::move(run.text),
                 images.renders() ? images.of(run.observations) : std::move(run.observations),
                 run.outcome});
    if (run.episode_done) break;
  }
  ep.success = ep.raw_return > 0.0;
  if (ep.truncated && ep.subgoals.empty())
    throw std::runtime_error("collect_episode: the prefix alone exceeds the model's capacity");
  ep.history = episode.history();
  episode.all_images(ep.images);
  return ep;
}

}  // namespace vlmhrl::agent
