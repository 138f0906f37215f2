// Evaluation of a skill network on a level the way the HRL agent runs skills: eval-mode
// BatchNorm (running statistics), argmax actions, the level's mission as the instruction,
// many episodes in lock-step batches. Episode i uses seed eval_seed(seed, i), a stream kept
// apart from the training seeds.
#pragma once

#include <cstdint>
#include <string_view>

#include "vlmhrl/skills/acmodel.h"
#include "vlmhrl/skills/vocab.h"

namespace vlmhrl::skills {

struct EvalResult {
  int episodes = 0;
  double success_rate = 0.0;  // raw return > 0
  double return_mean = 0.0, return_std = 0.0;
  double steps_mean = 0.0;
  // Failed episodes by how they ended: at the step limit (wandering, loops) or earlier, by a
  // terminating wrong action (e.g. picking up another object than the mission's).
  int failed_at_step_limit = 0, failed_early = 0;
};

uint64_t eval_seed(uint64_t seed, int episode);

// vocab grows if the level uses words the skill has never seen (their embeddings are
// untrained rows). batch = concurrent episodes.
// sample: draw actions from the policy instead of argmax (diagnostic; seeded by seed).
// batch_stats: BatchNorm on the batch's statistics, as in training (diagnostic; the
// running statistics are left unchanged).
EvalResult evaluate(ACModel& model, Vocab& vocab, std::string_view level, int episodes,
                    uint64_t seed, int batch = 64, bool sample = false, bool batch_stats = false);

}  // namespace vlmhrl::skills
