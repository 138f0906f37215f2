#include "vlmhrl/agent/ppo.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <stdexcept>
#include <string>
#include <utility>

#include "vlmhrl/agent/episode_transfer.h"
#include "vlmhrl/base/communicator.h"
#include "vlmhrl/model/ops/categorical.h"
#include "vlmhrl/model/ops/ppo.h"

namespace vlmhrl::agent {

using model::TensorView;

void subgoal_gae(std::span<const float> rewards, std::span<const float> values, float gamma,
                 float lambda, std::span<float> advantages, std::span<float> returns) {
  const size_t K = rewards.size();
  if (values.size() != K || advantages.size() != K || returns.size() != K)
    throw std::invalid_argument("subgoal_gae: " + std::to_string(K) + " rewards but " +
                                std::to_string(values.size()) + " values, " +
                                std::to_string(advantages.size()) + " advantages, " +
                                std::to_string(returns.size()) + " returns");
  float next_adv = 0.0f;
  for (size_t i = K; i-- > 0;) {
    const float nm = i + 1 < K ? 1.0f : 0.0f;
    const float next_value = i + 1 < K ? values[i + 1] : 0.0f;
    const float delta = rewards[i] + gamma * next_value * nm - values[i];
    const float a = delta + gamma * lambda * next_adv * nm;
    advantages[i] = a;
    returns[i] = values[i] + a;
    next_adv = a;
  }
}

void compute_advantages(HrlEpisode& ep, float gamma, float lambda) {
  const size_t K = ep.rewards.size();
  ep.advantages.assign(K, 0.0f);
  ep.returns.assign(K, 0.0f);
  subgoal_gae(ep.rewards, ep.value_old, gamma, lambda, ep.advantages, ep.returns);
}

std::vector<std::vector<float>> eq1_weights(std::span<const int> num_subgoals) {
  int mns = 0;
  for (int k : num_subgoals) {
    if (k < 1) throw std::invalid_argument("eq1_weights: an episode has no subgoal");
    mns = std::max(mns, k);
  }
  std::vector<int> count(static_cast<size_t>(mns), 0);
  for (int k : num_subgoals)
    for (int i = 0; i < k; ++i) ++count[static_cast<size_t>(i)];
  std::vector<std::vector<float>> w;
  for (int k : num_subgoals) {
    std::vector<float> row(static_cast<size_t>(k));
    for (int i = 0; i < k; ++i)
      row[static_cast<size_t>(i)] =
          1.0f / (static_cast<float>(mns) * static_cast<float>(count[static_cast<size_t>(i)]));
    w.push_back(std::move(row));
  }
  return w;
}

namespace {

TensorView copy_to(model::Arena& arena, std::span<const float> v) {
  TensorView t = arena.alloc({static_cast<int64_t>(v.size())});
  std::memcpy(t.data, v.data(), sizeof(float) * v.size());
  return t;
}

}  // namespace

LossTerms eq1_episode_loss(TensorView logp, TensorView entropy, TensorView value,
                           const EpisodeTargets& t, std::span<const float> weights,
                           const LossCoefs& coefs, TensorView dlogits, TensorView dvalue,
                           model::Arena& arena) {
  const int64_t K = static_cast<int64_t>(t.actions.size());
  const int64_t A = logp.cols();
  if (logp.rows() != K || entropy.numel() != K || value.numel() != K ||
      static_cast<int64_t>(weights.size()) != K || static_cast<int64_t>(t.logp_old.size()) != K ||
      static_cast<int64_t>(t.value_old.size()) != K ||
      static_cast<int64_t>(t.advantages.size()) != K || static_cast<int64_t>(t.returns.size()) != K)
    throw std::invalid_argument("eq1_episode_loss: inconsistent sizes for K = " +
                                std::to_string(K) + " subgoals (logp " + logp.str() + ")");
  TensorView logp_a = arena.alloc({K});
  for (int64_t k = 0; k < K; ++k) {
    const int32_t a = t.actions[static_cast<size_t>(k)];
    if (a < 0 || a >= A)
      throw std::invalid_argument("eq1_episode_loss: action " + std::to_string(a) +
                                  " outside [0, " + std::to_string(A) + ")");
    logp_a.data[k] = logp.data[k * A + a];
  }
  TensorView lp_old = copy_to(arena, t.logp_old), v_old = copy_to(arena, t.value_old);
  TensorView adv = copy_to(arena, t.advantages), ret = copy_to(arena, t.returns);
  TensorView v = value.reshape({K});
  TensorView pol = arena.alloc({K}), val = arena.alloc({K});
  model::ppo_policy_loss_forward(pol, logp_a, lp_old, adv, coefs.clip_eps);
  model::ppo_value_loss_forward(val, v, v_old, ret, coefs.clip_eps);
  LossTerms terms;
  for (int64_t k = 0; k < K; ++k) {
    const double w = weights[static_cast<size_t>(k)];
    const double h = entropy.data[k];
    terms.policy += w * pol.data[k];
    terms.value += w * val.data[k];
    terms.entropy += w * h;
    terms.loss += w * (pol.data[k] + coefs.value_coef * val.data[k] - coefs.entropy_coef * h);
  }
  if (!dlogits.empty()) {
    TensorView w_pol = copy_to(arena, weights);
    TensorView dlogp_a = arena.alloc_zero({K});
    model::ppo_policy_loss_backward(dlogp_a, w_pol, logp_a, lp_old, adv, coefs.clip_eps);
    TensorView dent = arena.alloc({K});
    for (int64_t k = 0; k < K; ++k) dent.data[k] = -coefs.entropy_coef * w_pol.data[k];
    std::memset(dlogits.data, 0, sizeof(float) * static_cast<size_t>(dlogits.numel()));
    model::categorical_backward(dlogits, dlogp_a, dent, logp, t.actions);
  }
  if (!dvalue.empty()) {
    TensorView w_val = arena.alloc({K});
    for (int64_t k = 0; k < K; ++k)
      w_val.data[k] = coefs.value_coef * weights[static_cast<size_t>(k)];
    TensorView dv = dvalue.reshape({K});
    std::memset(dv.data, 0, sizeof(float) * static_cast<size_t>(K));
    model::ppo_value_loss_backward(dv, w_val, v, v_old, ret, coefs.clip_eps);
  }
  return terms;
}

SparseRowAdam::SparseRowAdam(model::FlamingoPolicy& policy, model::Adam& adam)
    : policy_(policy), adam_(adam), wte_(policy.params().at("lm.wte.weight")) {}

bool SparseRowAdam::dense() const {
  return adam_.config().weight_decay != 0.0f;
}

void SparseRowAdam::sync() {
  model::ParamStore& ps = policy_.params();
  const model::ParamInfo& w = ps.info(wte_);
  const int64_t rows = w.shape[0], cols = w.numel / rows;
  if (seen_steps_ != adam_.steps()) {  // first call, or the state was changed elsewhere
    active_.assign(static_cast<size_t>(rows), 0);
    rows_.clear();
    const float* m = adam_.m() + w.offset;
    const float* v = adam_.v() + w.offset;
    const float* g = ps.grads() + w.offset;
    for (int64_t r = 0; r < rows; ++r) {
      bool nz = false;
      for (int64_t c = 0; c < cols && !nz; ++c) {
        const int64_t i = r * cols + c;
        nz = m[i] != 0.0f || v[i] != 0.0f || g[i] != 0.0f;
      }
      if (nz) {
        active_[static_cast<size_t>(r)] = 1;
        rows_.push_back(static_cast<int32_t>(r));
      }
    }
    seen_steps_ = adam_.steps();
  }
  bool added = false;
  for (const int32_t r : policy_.wte_rows_written()) {
    if (r < 0 || r >= rows || active_[static_cast<size_t>(r)]) continue;
    active_[static_cast<size_t>(r)] = 1;
    rows_.push_back(r);
    added = true;
  }
  if (added) std::sort(rows_.begin(), rows_.end());
}

template <class F>
void SparseRowAdam::for_each_range(F&& f) {
  model::ParamStore& ps = policy_.params();
  for (size_t id = 0; id < ps.count(); ++id) {
    const model::ParamInfo& p = ps.infos()[id];
    if (p.frozen) continue;
    if (static_cast<model::ParamStore::Id>(id) != wte_) {
      f(p.offset, p.numel);
      continue;
    }
    const int64_t cols = p.numel / p.shape[0];
    // Consecutive active rows form one range (the same element order as a dense pass).
    size_t i = 0;
    while (i < rows_.size()) {
      size_t j = i + 1;
      while (j < rows_.size() && rows_[j] == rows_[j - 1] + 1) ++j;
      f(p.offset + static_cast<size_t>(rows_[i]) * static_cast<size_t>(cols),
        static_cast<int64_t>(j - i) * cols);
      i = j;
    }
  }
}

double SparseRowAdam::clip_grad_norm(double max_norm) {
  model::ParamStore& ps = policy_.params();
  if (dense()) return model::clip_grad_norm(ps, max_norm);
  sync();
  // The same partial sums as model::grad_norm, minus exact zeros: the same bits.
  model::SquareSums ss;
  for_each_range([&](size_t off, int64_t n) { ss.add(ps.grads(), off, n); });
  const double norm = std::sqrt(ss.total());
  const double scale = max_norm / (norm + 1e-6);
  if (scale < 1.0) {
    const auto s = static_cast<float>(scale);
    for_each_range([&](size_t off, int64_t n) {
      float* g = ps.grads() + off;
      for (int64_t i = 0; i < n; ++i) g[i] *= s;
    });
  }
  return norm;
}

void SparseRowAdam::step() {
  if (dense()) {
    adam_.step();
    return;
  }
  sync();
  std::vector<std::pair<size_t, int64_t>> ranges;
  for_each_range([&](size_t off, int64_t n) { ranges.emplace_back(off, n); });
  adam_.step_ranges(ranges);
  seen_steps_ = adam_.steps();
}

HrlPpo::HrlPpo(model::FlamingoPolicy& policy, model::Adam& adam, PpoConfig config,
               std::span<const uint8_t> action_mask, std::shared_ptr<base::Communicator> comm)
    : policy_(policy),
      adam_(adam),
      sparse_(policy, adam),
      config_(config),
      action_mask_(action_mask.begin(), action_mask.end()),
      comm_(std::move(comm)) {
  if (config_.epochs < 1 || config_.minibatch_episodes < 1)
    throw std::invalid_argument("ppo: epochs and minibatch_episodes must be >= 1");
}

std::vector<std::vector<float>> normalized_advantages(std::span<const std::span<const float>> adv) {
  double sum = 0, sq = 0;
  size_t n = 0;
  for (const auto& a : adv)
    for (float x : a) sum += x, sq += static_cast<double>(x) * x, ++n;
  const double mean = n ? sum / n : 0.0;
  const double sd = n ? std::sqrt(std::max(0.0, sq / n - mean * mean)) : 0.0;
  std::vector<std::vector<float>> out;
  for (const auto& a : adv) {
    out.emplace_back(a.size());
    for (size_t i = 0; i < a.size(); ++i)
      out.back()[i] = static_cast<float>((a[i] - mean) / (sd + 1e-8));
  }
  return out;
}

MinibatchStats HrlPpo::update_minibatch(std::span<HrlEpisode* const> episodes) {
  return step(episodes, /*shared=*/false);
}

namespace {

void check_trainable(const HrlEpisode& ep) {
  const int K = ep.num_subgoals();
  if (K < 1 || ep.advantages.size() != static_cast<size_t>(K) ||
      ep.history.decision_positions.size() < static_cast<size_t>(K))
    throw std::invalid_argument("ppo: episode without subgoals, advantages or decisions");
}

// The process that takes each minibatch entry: the costliest first, each to the process with
// the least cost so far (ties: the lower index), the same on every process.
std::vector<int> balance(std::span<const int64_t> cost, int processes) {
  std::vector<size_t> order(cost.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(),
                   [&](size_t a, size_t b) { return cost[a] > cost[b]; });
  std::vector<int64_t> load(static_cast<size_t>(processes), 0);
  std::vector<int> owner(cost.size(), 0);
  for (const size_t j : order) {
    const auto least = static_cast<int>(std::min_element(load.begin(), load.end()) - load.begin());
    owner[j] = least;
    load[static_cast<size_t>(least)] += cost[j];
  }
  return owner;
}

}  // namespace

MinibatchStats HrlPpo::step(std::span<HrlEpisode* const> batch, bool shared) {
  const model::FlamingoConfig& mc = policy_.config();
  const int64_t L = mc.resampler.num_latents, d = mc.d(), A = mc.heads.num_actions;
  const int64_t bytes = mc.image_bytes();
  if (batch.empty()) throw std::invalid_argument("ppo: empty minibatch");
  std::vector<int> ks;
  std::vector<int64_t> tokens_used, media_used;
  const bool trim =
      config_.trim_after_last_decision && mc.vision.bn_mode == model::BnMode::kRunningStats;
  for (HrlEpisode* ep : batch) {
    check_trainable(*ep);
    const int K = ep->num_subgoals();
    ks.push_back(K);
    const int64_t M = static_cast<int64_t>(ep->history.media.size());
    if (static_cast<int64_t>(ep->images.size()) != M * bytes)
      throw std::invalid_argument("ppo: episode has " + std::to_string(ep->images.size()) +
                                  " image bytes for " + std::to_string(M) + " images");
    // Causality: the outputs at D[0..K-1] do not depend on the tokens after D[K-1] (the last
    // subgoal's text, images and status), nor on those images. With per-image BatchNorm
    // (running statistics) dropping them is exact; with batch statistics every image of the
    // final history stays in the batch (docs/design/high-level-policy.md §6.4).
    int64_t T_used = static_cast<int64_t>(ep->history.ids.size()), M_used = M;
    if (trim) {
      T_used = ep->history.decision_positions[static_cast<size_t>(K - 1)] + 1;
      M_used = 0;
      for (int64_t t = 0; t < T_used; ++t) M_used += ep->history.media_locations[t] != 0;
    }
    tokens_used.push_back(T_used);
    media_used.push_back(M_used);
  }
  // This process's entries of the minibatch: all of them alone, else a share balanced by
  // the tokens and images each entry runs.
  std::vector<size_t> mine;
  if (shared) {
    std::vector<int64_t> cost(batch.size());
    for (size_t j = 0; j < batch.size(); ++j) cost[j] = tokens_used[j] + media_used[j];
    const std::vector<int> owner = balance(cost, comm_->size());
    for (size_t j = 0; j < batch.size(); ++j)
      if (owner[j] == comm_->rank()) mine.push_back(j);
  } else {
    for (size_t j = 0; j < batch.size(); ++j) mine.push_back(j);
  }
  images_.clear();
  media_index_.clear();
  std::vector<int64_t> first_image(batch.size(), 0);
  for (const size_t j : mine) {
    first_image[j] = static_cast<int64_t>(media_index_.size());
    const HrlEpisode& ep = *batch[j];
    images_.insert(images_.end(), ep.images.begin(), ep.images.begin() + media_used[j] * bytes);
    for (int64_t m = 0; m < media_used[j]; ++m) media_index_.push_back(static_cast<int32_t>(m));
  }
  const auto weights = eq1_weights(ks);
  const int64_t N = static_cast<int64_t>(media_index_.size());
  std::vector<std::vector<float>> norm_adv;
  if (config_.normalize_advantages) {
    std::vector<std::span<const float>> adv;
    for (size_t j = 0; j < batch.size(); ++j)
      adv.emplace_back(batch[j]->advantages.data(), static_cast<size_t>(ks[j]));
    norm_adv = normalized_advantages(adv);
  }

  policy_.zero_grad();
  encode_arena_.reset();
  model::FlamingoEncodePass enc;
  TensorView latents, dlatents;
  if (N > 0) {
    latents = policy_.encode_images(enc, images_, media_index_, encode_arena_, !shared);
    dlatents = encode_arena_.alloc_zero({N, L, d});
  }
  if (shared) policy_.update_bn_stats_shared(enc, [this](std::span<double> v) { comm_->sum(v); });
  MinibatchStats stats;
  for (const size_t j : mine) {
    HrlEpisode& ep = *batch[j];
    const int64_t K = ks[j];
    const int64_t M = media_used[j];
    const auto T_used = static_cast<size_t>(tokens_used[j]);
    episode_arena_.reset();
    model::FlamingoEpisode fe;
    fe.ids = std::span<const int32_t>(ep.history.ids).first(T_used);
    fe.media_locations = std::span<const uint8_t>(ep.history.media_locations).first(T_used);
    fe.decision_positions =
        std::span<const int32_t>(ep.history.decision_positions).first(static_cast<size_t>(K));
    fe.action_mask = action_mask_;
    TensorView lat(latents.data + first_image[j] * L * d, {M, L, d});
    TensorView dlat(dlatents.data + first_image[j] * L * d, {M, L, d});
    model::FlamingoEpisodePass pass;
    const model::FlamingoOutputs out = policy_.forward(pass, fe, lat, episode_arena_, false);
    TensorView dlogits = episode_arena_.alloc({K, A});
    TensorView dvalue = episode_arena_.alloc({K});
    EpisodeTargets t{ep.actions, ep.logp_old, ep.value_old, ep.advantages, ep.returns};
    if (config_.normalize_advantages) t.advantages = norm_adv[j];
    stats.terms += eq1_episode_loss(out.logp, out.entropy, out.value, t, weights[j], config_.loss,
                                    dlogits, dvalue, episode_arena_);
    std::vector<float> lp(static_cast<size_t>(K));
    for (int64_t k = 0; k < K; ++k) lp[k] = out.logp.data[k * A + ep.actions[k]];
    stats.logp.push_back(std::move(lp));
    policy_.backward(pass, dlogits, dvalue, dlat, episode_arena_);
  }
  if (N > 0) policy_.encode_backward(enc, dlatents, encode_arena_);
  if (shared) {
    sum_gradients();
    double t[4] = {stats.terms.loss, stats.terms.policy, stats.terms.value, stats.terms.entropy};
    comm_->sum(t);
    stats.terms = LossTerms{t[0], t[1], t[2], t[3]};
  }
  stats.grad_norm = sparse_.clip_grad_norm(config_.max_grad_norm);
  sparse_.step();
  return stats;
}

void HrlPpo::sum_gradients() {
  model::ParamStore& ps = policy_.params();
  const model::ParamStore::Id wte = ps.at("lm.wte.weight");
  // The token-embedding rows any process wrote: the only nonzero ones of its gradient.
  std::vector<int32_t> rows;
  if (!ps.frozen(wte)) {
    const auto mine = policy_.wte_rows_written();
    rows = base::all_gather_values<int32_t>(*comm_, mine);
    std::sort(rows.begin(), rows.end());
    rows.erase(std::unique(rows.begin(), rows.end()), rows.end());
    policy_.note_wte_rows_written(rows);
  }
  // Every trainable gradient, lm.wte by those rows, packed into one buffer for one sum.
  std::vector<std::pair<size_t, size_t>> ranges;
  for (size_t id = 0; id < ps.count(); ++id) {
    const model::ParamInfo& p = ps.infos()[id];
    if (p.frozen) continue;
    if (static_cast<model::ParamStore::Id>(id) != wte) {
      ranges.emplace_back(p.offset, static_cast<size_t>(p.numel));
      continue;
    }
    const auto cols = static_cast<size_t>(p.numel / p.shape[0]);
    for (const int32_t r : rows) ranges.emplace_back(p.offset + r * cols, cols);
  }
  size_t n = 0;
  for (const auto& [off, len] : ranges) n += len;
  grad_buffer_.resize(n);
  float* g = ps.grads();
  size_t at = 0;
  for (const auto& [off, len] : ranges) {
    std::memcpy(grad_buffer_.data() + at, g + off, len * sizeof(float));
    at += len;
  }
  comm_->sum(std::span<float>(grad_buffer_));
  at = 0;
  for (const auto& [off, len] : ranges) {
    std::memcpy(g + off, grad_buffer_.data() + at, len * sizeof(float));
    at += len;
  }
}

UpdateStats HrlPpo::update(std::vector<HrlEpisode>& episodes, AgentRng& rng) {
  if (comm_ && comm_->size() > 1)
    throw std::logic_error("ppo: update() is one process's; with several use update_shared()");
  std::vector<int> positions(episodes.size());
  for (size_t i = 0; i < positions.size(); ++i) positions[i] = static_cast<int>(i);
  return update_shared(episodes, positions, static_cast<int>(episodes.size()), rng);
}

UpdateStats HrlPpo::update_shared(std::vector<HrlEpisode>& mine, std::span<const int> positions,
                                  int total, AgentRng& rng) {
  if (positions.size() != mine.size())
    throw std::invalid_argument("ppo: " + std::to_string(mine.size()) + " episodes but " +
                                std::to_string(positions.size()) + " positions");
  const auto n = static_cast<size_t>(total);
  const size_t mb = static_cast<size_t>(config_.minibatch_episodes);
  UpdateStats total_stats;
  if (n < mb) return total_stats;
  std::vector<HrlEpisode*> at(n, nullptr);
  const auto place = [&](size_t p, HrlEpisode* ep) {
    if (p >= n || at[p] != nullptr)
      throw std::invalid_argument("ppo: episode position " + std::to_string(p) +
                                  " repeated or outside [0, " + std::to_string(n) + ")");
    at[p] = ep;
  };
  for (size_t i = 0; i < mine.size(); ++i) place(static_cast<size_t>(positions[i]), &mine[i]);
  const bool shared = comm_ && comm_->size() > 1;
  if (shared) {
    // Every process gets every episode (a few kilobytes each), so that each minibatch can be
    // split evenly whoever collected its episodes: [position u32, update fields]...
    std::vector<uint8_t> wire;
    for (size_t i = 0; i < mine.size(); ++i) {
      const auto p = static_cast<uint32_t>(positions[i]);
      const auto* pb = reinterpret_cast<const uint8_t*>(&p);
      wire.insert(wire.end(), pb, pb + sizeof(p));
      append_update_fields(mine[i], wire);
    }
    const auto parts = comm_->all_gather(wire);
    others_.clear();
    others_.reserve(n);  // stable addresses for `at`
    for (int r = 0; r < comm_->size(); ++r) {
      if (r == comm_->rank()) continue;
      const std::vector<uint8_t>& b = parts[static_cast<size_t>(r)];
      for (size_t off = 0; off < b.size();) {
        uint32_t p = 0;
        if (off + sizeof(p) > b.size()) throw std::runtime_error("ppo: truncated episode bytes");
        std::memcpy(&p, b.data() + off, sizeof(p));
        off += sizeof(p);
        others_.push_back(read_update_fields(b, off));
        place(p, &others_.back());
      }
    }
  }
  for (size_t p = 0; p < n; ++p)
    if (at[p] == nullptr)
      throw std::invalid_argument("ppo: no process holds episode " + std::to_string(p) + " of " +
                                  std::to_string(n));
  std::vector<size_t> order(n);
  for (int epoch = 0; epoch < config_.epochs; ++epoch) {
    for (size_t i = 0; i < n; ++i) order[i] = i;
    for (size_t i = n; i > 1; --i) std::swap(order[i - 1], order[rng.below(i)]);
    for (size_t b = 0; b + mb <= n; b += mb) {
      std::vector<HrlEpisode*> batch;
      for (size_t i = b; i < b + mb; ++i) batch.push_back(at[order[i]]);
      const MinibatchStats s = step(batch, shared);
      total_stats.terms += s.terms;
      total_stats.grad_norm += s.grad_norm;
      ++total_stats.minibatches;
    }
  }
  if (total_stats.minibatches > 0) {
    const double inv = 1.0 / total_stats.minibatches;
    total_stats.terms.loss *= inv;
    total_stats.terms.policy *= inv;
    total_stats.terms.value *= inv;
    total_stats.terms.entropy *= inv;
    total_stats.grad_norm *= inv;
  }
  return total_stats;
}

}  // namespace vlmhrl::agent
