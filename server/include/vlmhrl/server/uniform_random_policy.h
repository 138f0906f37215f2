// UniformRandomPolicy: a baseline and test placeholder, NOT the product policy.
//
// It ignores the history and draws each subgoal of the task with probability 1/N from the
// query's seed (probs all 1/N, value 0, log_prob -log N). Greedy queries get subgoal 0 (all
// subgoals tie; the lowest id wins). It is what the server serves until a trained policy
// (agent/ + model/) is published, and the yardstick a trained policy must beat.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "vlmhrl/server/policy.h"

namespace vlmhrl::server {

class UniformRandomPolicy final : public SubgoalPolicy {
 public:
  explicit UniformRandomPolicy(std::uint64_t version) : version_(version) {}
  std::vector<Proposal> propose_batch(const std::vector<ProposalQuery>& queries) const override;
  std::uint64_t version() const override { return version_; }
  std::string describe() const override { return "uniform-random baseline"; }

 private:
  std::uint64_t version_;
};

}  // namespace vlmhrl::server
