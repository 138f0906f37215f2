#include "vlmhrl/server/uniform_random_policy.h"

#include <cmath>
#include <stdexcept>

#include "vlmhrl/server/rng.h"

namespace vlmhrl::server {

std::vector<Proposal> UniformRandomPolicy::propose_batch(
    const std::vector<ProposalQuery>& queries) const {
  std::vector<Proposal> out;
  out.reserve(queries.size());
  for (const ProposalQuery& q : queries) {
    if (!q.task || q.task->subgoals.empty()) {
      throw std::invalid_argument("UniformRandomPolicy: query without a subgoal set");
    }
    const auto n = static_cast<std::uint32_t>(q.task->subgoals.size());
    std::uint64_t state = q.seed;
    Proposal p;
    p.subgoal_id = q.greedy ? 0 : uniform_below(state, n);
    p.text = q.task->subgoals[p.subgoal_id].text;
    p.skill = q.task->subgoals[p.subgoal_id].skill;
    p.value = 0.0F;
    p.log_prob = -std::log(static_cast<float>(n));
    p.probs.assign(n, 1.0F / static_cast<float>(n));
    p.policy_version = version_;
    out.push_back(std::move(p));
  }
  return out;
}

}  // namespace vlmhrl::server
