// How a task's subgoal set maps onto the policy's actor outputs.
//
// The actor covers heads.num_actions subgoals. With 84 outputs (the full six-skill
// vocabulary, docs/design/high-level-policy.md §6.1) a task's subgoals are found in that vocabulary
// by text and every other output is masked (probability exactly 0). With exactly as many outputs as
// the task has subgoals, subgoal i is output i and nothing is masked.
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <vector>

namespace vlmhrl::agent {

class ActionSpace {
 public:
  ActionSpace() = default;
  // Throws std::invalid_argument naming the text when a subgoal is not in the vocabulary, or
  // when num_actions fits neither rule.
  ActionSpace(const std::vector<std::string>& subgoal_texts, int num_actions);

  int num_subgoals() const { return static_cast<int>(actions_.size()); }
  int num_actions() const { return num_actions_; }
  // Actor output of task subgoal i.
  int action(int subgoal) const { return actions_.at(static_cast<size_t>(subgoal)); }
  const std::vector<int32_t>& actions() const { return actions_; }
  // Task subgoal of actor output a; throws std::out_of_range for a masked output.
  int subgoal(int action) const;
  // The task subgoal drawn from one row of actor log-probabilities with the uniform u in
  // [0, 1) (the engine's categorical sampler: masked outputs have probability 0), or the most
  // likely one.
  int sample_subgoal(const float* logp_row, double u) const;
  int greedy_subgoal(const float* logp_row) const;
  // One byte per actor output (nonzero = allowed), or empty when everything is allowed.
  std::span<const uint8_t> mask() const { return mask_; }
  // Probabilities of the task's subgoals from one row of actor log-probabilities.
  std::vector<float> subgoal_probs(const float* logp_row) const;

 private:
  int num_actions_ = 0;
  std::vector<int32_t> actions_;
  std::vector<uint8_t> mask_;
};

}  // namespace vlmhrl::agent
