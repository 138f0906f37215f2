#include "vlmhrl/agent/action_space.h"

#include <cmath>
#include <stdexcept>
#include <string>

#include "vlmhrl/env/subgoals.h"
#include "vlmhrl/model/ops/categorical.h"

namespace vlmhrl::agent {

ActionSpace::ActionSpace(const std::vector<std::string>& subgoal_texts, int num_actions)
    : num_actions_(num_actions) {
  if (subgoal_texts.empty()) throw std::invalid_argument("action space: empty subgoal set");
  const auto& vocab = env::six_skill_vocabulary();
  if (num_actions == static_cast<int>(vocab.size())) {
    mask_.assign(static_cast<size_t>(num_actions), 0);
    for (const std::string& text : subgoal_texts) {
      int found = -1;
      for (const env::Subgoal& sg : vocab)
        if (sg.text == text) found = sg.id;
      if (found < 0)
        throw std::invalid_argument("action space: subgoal \"" + text +
                                    "\" is not in the 84-subgoal vocabulary");
      if (mask_[static_cast<size_t>(found)])
        throw std::invalid_argument("action space: subgoal \"" + text + "\" appears twice");
      mask_[static_cast<size_t>(found)] = 1;
      actions_.push_back(found);
    }
  } else if (num_actions == static_cast<int>(subgoal_texts.size())) {
    for (int i = 0; i < num_actions; ++i) actions_.push_back(i);
  } else {
    throw std::invalid_argument("action space: the actor has " + std::to_string(num_actions) +
                                " outputs; expected 84 or the task's " +
                                std::to_string(subgoal_texts.size()) + " subgoals");
  }
}

std::vector<float> ActionSpace::subgoal_probs(const float* logp_row) const {
  std::vector<float> p(actions_.size());
  for (size_t i = 0; i < actions_.size(); ++i) p[i] = std::exp(logp_row[actions_[i]]);
  return p;
}

int ActionSpace::subgoal(int action) const {
  for (size_t i = 0; i < actions_.size(); ++i)
    if (actions_[i] == action) return static_cast<int>(i);
  throw std::out_of_range("action space: actor output " + std::to_string(action) +
                          " is not one of the task's subgoals");
}

int ActionSpace::sample_subgoal(const float* logp_row, double u) const {
  return subgoal(model::categorical_sample(logp_row, num_actions_, u));
}

int ActionSpace::greedy_subgoal(const float* logp_row) const {
  return subgoal(model::categorical_argmax(logp_row, num_actions_));
}

}  // namespace vlmhrl::agent
