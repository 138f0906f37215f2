// Collecting one HRL episode with the Flamingo policy (docs/design/high-level-policy.md §6.2-§6.5,
// Algorithm 1): reset the level, build the prefix with the goal and o_0, then at every subgoal
// boundary extend the model's per-episode state with only the new tokens and images (each image is
// encoded once, the LM keys/values are kept), choose a subgoal (sample, or argmax when greedy),
// execute it with the SkillExecutor and append its record to the history.
//
// The episode ends when the env is done. It is also cut off (return 0, no success) when the
// next subgoal would overflow the model's token or image capacity; `truncated` says so.
#pragma once

#include <cstdint>
#include <vector>

#include "vlmhrl/agent/action_space.h"
#include "vlmhrl/agent/history.h"
#include "vlmhrl/agent/incremental_episode.h"
#include "vlmhrl/agent/rng.h"
#include "vlmhrl/agent/skill_executor.h"
#include "vlmhrl/env/levels.h"
#include "vlmhrl/model/arena.h"
#include "vlmhrl/model/bpe_tokenizer.h"
#include "vlmhrl/model/flamingo/policy.h"

namespace vlmhrl::agent {

struct RolloutConfig {
  HistoryMode history_mode = HistoryMode::kAbstract;
  HistoryStyle history_style = HistoryStyle::kAuthor;
  int skill_budget = 16;       // primitive steps per subgoal before Failure (paper: 16)
  float reward_scale = 20.0f;  // training reward = scale * env reward
};

// One collected episode with everything the PPO update needs.
struct HrlEpisode {
  uint64_t env_seed = 0;
  std::string goal;
  TokenizedHistory history;  // the final history (decision_positions has K or K+1 entries)
  // history.media.size() images of the policy's kind (ObservationImages), in attachment order
  std::vector<uint8_t> images;
  // Per subgoal k = 0..K-1:
  std::vector<int32_t> subgoals;  // index into the task's set
  std::vector<int32_t> actions;   // actor output (ActionSpace::action)
  std::vector<float> logp_old;    // log pi(a_k) at rollout time
  std::vector<float> value_old;   // V(h_k) at rollout time
  std::vector<float> rewards;     // reward_scale * env reward of the subgoal's last step
  std::vector<int32_t> steps;     // primitive steps of the subgoal
  std::vector<SubgoalOutcome> outcomes;
  std::vector<float> advantages, returns;  // filled by compute_advantages()
  double raw_return = 0.0;                 // env return (unscaled)
  bool success = false;                    // raw return > 0
  bool truncated = false;                  // cut off at the model's capacity
  int frames = 0;                          // primitive steps
  int num_subgoals() const { return static_cast<int>(subgoals.size()); }
};

// rng == nullptr: greedy (argmax) proposals, as in evaluation.
HrlEpisode collect_episode(model::FlamingoPolicy& policy, const model::BpeTokenizer& tokenizer,
                           const env::Level& level, uint64_t env_seed, const ActionSpace& actions,
                           SkillExecutor& executor, const RolloutConfig& config, AgentRng* rng,
                           model::Arena& arena);

}  // namespace vlmhrl::agent
