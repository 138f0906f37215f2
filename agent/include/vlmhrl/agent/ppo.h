// The high-level PPO of Algorithm 1 (docs/design/high-level-policy.md §6.5-§6.7): per-subgoal GAE,
// the per-subgoal loss terms of Equation 1 with the mask normalisation, and the minibatch update
// (encode every image of the minibatch once, forward per episode on its final history, backward per
// episode, one encode_backward, global grad-norm clip, Adam step; the clip and the step skip the
// token-embedding rows that are exactly zero, see SparseRowAdam).
#pragma once

#include <cstdint>
#include <memory>
#include <span>
#include <vector>

#include "vlmhrl/agent/rng.h"
#include "vlmhrl/agent/rollout.h"
#include "vlmhrl/base/communicator.h"
#include "vlmhrl/model/arena.h"
#include "vlmhrl/model/flamingo/policy.h"
#include "vlmhrl/model/optim.h"

namespace vlmhrl::agent {

// docs/design/high-level-policy.md §6.5, backwards over the subgoals k = K-1..0 (the discount is
// per subgoal):
//   nm = 0 for the last subgoal, else 1
//   delta_k = r_k + gamma V_{k+1} nm - V_k;  A_k = delta_k + gamma lambda A_{k+1} nm
//   Ret_k = V_k + A_k.  No bootstrap: episodes run to termination.
void subgoal_gae(std::span<const float> rewards, std::span<const float> values, float gamma,
                 float lambda, std::span<float> advantages, std::span<float> returns);
// Fills ep.advantages and ep.returns.
void compute_advantages(HrlEpisode& ep, float gamma, float lambda);

struct LossCoefs {
  float clip_eps = 0.1f;        // policy and value clipping (paper: 0.1)
  float value_coef = 0.5f;      // c_V
  float entropy_coef = 0.002f;  // c_H (paper)
};

// Equation 1's weights for a minibatch whose episodes have num_subgoals[j] = K_j subgoals:
// w[j][i] = 1 / (MNS * count_i), MNS = max_j K_j, count_i = #{j : K_j > i}, so that
// L = sum_j sum_i w[j][i] l_j^(i).
std::vector<std::vector<float>> eq1_weights(std::span<const int> num_subgoals);

// Weighted sums (with the Eq. 1 weights) of the loss and its terms.
struct LossTerms {
  double loss = 0.0, policy = 0.0, value = 0.0, entropy = 0.0;
  LossTerms& operator+=(const LossTerms& o) {
    loss += o.loss, policy += o.policy, value += o.value, entropy += o.entropy;
    return *this;
  }
};

// What the loss of one episode compares against (K entries each).
struct EpisodeTargets {
  std::span<const int32_t> actions;
  std::span<const float> logp_old, value_old, advantages, returns;
};

// One episode's part of L: sum_i w_i (L_pol + c_V L_val - c_H H) at its K decisions.
// logp [K,A] log-probabilities, value [K], entropy [K] from a forward. When dlogits [K,A] /
// dvalue [K] are given they are overwritten with dL/dlogits and dL/dvalue.
LossTerms eq1_episode_loss(model::TensorView logp, model::TensorView entropy,
                           model::TensorView value, const EpisodeTargets& targets,
                           std::span<const float> weights, const LossCoefs& coefs,
                           model::TensorView dlogits, model::TensorView dvalue,
                           model::Arena& arena);

// Global grad-norm clipping and Adam steps over a FlamingoPolicy's parameters, bit for bit
// equal to model::clip_grad_norm(policy.params(), ...) and model::Adam::step(), that skip the
// token-embedding (lm.wte, 50257 rows) rows whose gradient, first and second moments are all
// zero: for such a row Adam's update is exactly 0 and its moments stay 0, and its squared
// gradient adds exactly 0 to the norm. A row joins the active set when backward() writes its
// gradient (FlamingoPolicy::wte_rows_written) and stays in it. When the Adam state was changed
// elsewhere (another step count, e.g. a loaded checkpoint) the active set is rebuilt from the
// nonzero rows of m, v and the gradient. With weight decay every row changes, so both calls
// fall back to the dense functions. Contract: lm.wte's gradient is written only by the
// policy's backward() and cleared by its zero_grad() (as FlamingoPolicy::zero_grad assumes).
class SparseRowAdam {
 public:
  SparseRowAdam(model::FlamingoPolicy& policy, model::Adam& adam);
  // Returns the pre-clip norm (model::clip_grad_norm).
  double clip_grad_norm(double max_norm);
  void step();
  // Rebuild the active set at the next call (after writing Adam's m/v from outside).
  void invalidate() { seen_steps_ = -1; }
  // Active token-embedding rows (sorted); for tests.
  const std::vector<int32_t>& active_rows() const { return rows_; }

 private:
  bool dense() const;
  void sync();
  template <class F>
  void for_each_range(F&& f);  // f(offset, count) over every trainable float, in store order

  model::FlamingoPolicy& policy_;
  model::Adam& adam_;
  model::ParamStore::Id wte_ = -1;
  int64_t seen_steps_ = -1;  // adam steps after our last step (-1: not synced)
  std::vector<uint8_t> active_;
  std::vector<int32_t> rows_;
};

struct PpoConfig {
  int epochs = 4;              // K
  int minibatch_episodes = 4;  // M
  LossCoefs loss;
  float max_grad_norm = 0.5f;
  // Run the update forward only up to the last used decision position D[K-1] (and only the
  // images before it). Exact by causality; applied only with BnMode::kRunningStats (with batch
  // statistics the set of images changes the normalisation).
  bool trim_after_last_decision = true;
  // Not the paper's (it has no advantage normalisation, docs/research-matrix.md): a remedy that
  // standardises the minibatch's advantages (zero mean, unit standard deviation over its
  // subgoals) before the policy loss; the value targets are unchanged.
  bool normalize_advantages = false;
};

// (a - mean) / (std + 1e-8) over every entry of every episode's advantages (population std).
std::vector<std::vector<float>> normalized_advantages(std::span<const std::span<const float>> adv);

struct MinibatchStats {
  LossTerms terms;
  double grad_norm = 0.0;  // before clipping
  // Per episode of the minibatch: log pi(a_k) of the forward (before the Adam step).
  std::vector<std::vector<float>> logp;
};

struct UpdateStats {
  LossTerms terms;  // averaged over the minibatches
  double grad_norm = 0.0;
  int minibatches = 0;
};

class HrlPpo {
 public:
  // The policy's config must have dropout 0 for exact ratios (the forward runs with train =
  // false, so the LM's dropout is off regardless).
  // action_mask: the task's mask over the actor outputs (ActionSpace::mask), may be empty.
  // comm: the processes of a data-parallel run (null or size 1: this process alone).
  HrlPpo(model::FlamingoPolicy& policy, model::Adam& adam, PpoConfig config,
         std::span<const uint8_t> action_mask, std::shared_ptr<base::Communicator> comm = nullptr);

  // One gradient step on a minibatch of episodes (each with advantages computed), on this
  // process alone.
  MinibatchStats update_minibatch(std::span<HrlEpisode* const> episodes);
  // K epochs over the episodes: shuffle (rng), split into floor(N/M) minibatches, step each.
  // One process's: throws std::logic_error when built with several processes.
  UpdateStats update(std::vector<HrlEpisode>& episodes, AgentRng& rng);
  // The same over an iteration's `total` episodes spread over the processes: `mine` holds this
  // process's, mine[i] at position positions[i] of the iteration, and every process calls it
  // with the same rng state. The processes first exchange their episodes; each minibatch step
  // then runs the forward and backward of a share of its episodes balanced by their tokens and
  // images, adds the gradients (and the BatchNorm statistics, the loss terms) over the
  // processes, and clips and steps identically everywhere: the result equals one process's
  // update() over all the episodes up to the order of the additions.
  UpdateStats update_shared(std::vector<HrlEpisode>& mine, std::span<const int> positions,
                            int total, AgentRng& rng);
  const PpoConfig& config() const { return config_; }
  // Call after Adam's state was written from outside (a loaded checkpoint).
  void optimizer_state_changed() { sparse_.invalidate(); }

 private:
  // One gradient step. shared: this process takes its balanced share of the minibatch's
  // episodes, and gradients, BatchNorm statistics and loss terms are added over the processes.
  MinibatchStats step(std::span<HrlEpisode* const> batch, bool shared);
  // Adds every trainable gradient over the processes.
  void sum_gradients();

  model::FlamingoPolicy& policy_;
  model::Adam& adam_;
  SparseRowAdam sparse_;
  PpoConfig config_;
  std::vector<uint8_t> action_mask_;
  std::shared_ptr<base::Communicator> comm_;
  model::Arena encode_arena_, episode_arena_;
  std::vector<uint8_t> images_;
  std::vector<int32_t> media_index_;
  std::vector<HrlEpisode> others_;  // the other processes' episodes of the current update
  std::vector<float> grad_buffer_;
};

}  // namespace vlmhrl::agent
