#include "vlmhrl/skills/trainer.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <numeric>
#include <stdexcept>
#include <utility>

#include "vlmhrl/model/ops/categorical.h"
#include "vlmhrl/model/threads.h"

namespace vlmhrl::skills {

namespace {

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// Seed of episode `count` of env p: distinct streams per (seed, env, episode).
uint64_t episode_seed(uint64_t seed, int p, uint64_t count) {
  uint64_t s = seed * 0x9E3779B97F4A7C15ull ^ (static_cast<uint64_t>(p) << 40) ^ count;
  return model::splitmix64(s);
}

}  // namespace

// Frames of one collection, flattened k = p * T + t (docs/design/skill-ppo.md §2.4).
struct Trainer::Batch {
  int64_t n = 0;
  std::vector<uint8_t> obs;                                // [N,147]
  std::vector<int32_t> instr;                              // [N,kMaxWords]
  std::vector<int32_t> instr_len;                          // [N]
  std::vector<float> memory;                               // [N,256] pre-mask
  std::vector<float> mask;                                 // [N]
  std::vector<int32_t> action;                             // [N] action taken
  std::vector<int32_t> expert;                             // [N] expert label (imitation)
  std::vector<float> value, reward, logp, advantage, ret;  // [N]
  std::vector<float> next_value;                           // [P]
  std::vector<float> next_mask;                            // [P]
  void resize(int64_t frames, int procs) {
    n = frames;
    const size_t N = static_cast<size_t>(frames);
    obs.resize(N * kObsBytes);
    instr.resize(N * kMaxWords);
    instr_len.resize(N);
    memory.resize(N * kMemorySize);
    mask.resize(N);
    action.resize(N);
    expert.resize(N);
    value.resize(N), reward.resize(N), logp.resize(N), advantage.resize(N), ret.resize(N);
    next_value.resize(procs), next_mask.resize(procs);
  }
};

Trainer::Trainer(const TrainConfig& config, ACModel& model, Vocab& vocab,
                 std::shared_ptr<base::Communicator> comm)
    : config_(config),
      comm_(std::move(comm)),
      model_(model),
      vocab_(vocab),
      adam_(model.params(), model::AdamConfig{static_cast<float>(config.lr), 0.9f, 0.999f,
                                              static_cast<float>(config.adam_eps), 0.0f, false}),
      rng_(config.seed ^ 0x5DEECE66Dull),
      level_(env::make_level(config.level)),
      batch_(std::make_unique<Batch>()) {
  const auto& c = config_;
  if (c.procs < 1 || c.frames_per_proc < 1 || c.recurrence < 1 ||
      c.frames_per_proc % c.recurrence != 0 || c.batch_size % c.recurrence != 0 ||
      c.batch_size < c.recurrence || c.bc_batch_size % c.recurrence != 0 ||
      c.bc_batch_size < c.recurrence) {
    throw std::invalid_argument(
        "TrainConfig: frames_per_proc must be a multiple of recurrence and batch_size a "
        "multiple of recurrence (procs " +
        std::to_string(c.procs) + ", frames_per_proc " + std::to_string(c.frames_per_proc) +
        ", recurrence " + std::to_string(c.recurrence) + ", batch_size " +
        std::to_string(c.batch_size) + ")");
  }
  if (!(c.bc_expert_floor >= 0.0 && c.bc_expert_floor <= 1.0)) {
    throw std::invalid_argument("TrainConfig: bc_expert_floor must lie in [0, 1], got " +
                                std::to_string(c.bc_expert_floor));
  }
  if (comm_ && comm_->size() > 1) {
    // Every minibatch must give each process a sequence.
    const int64_t seqs = static_cast<int64_t>(c.procs) * c.frames_per_proc / c.recurrence;
    for (const int batch : {c.batch_size, c.bc_batch_size}) {
      const int64_t per = batch / c.recurrence, last = seqs % per;
      if (std::min(per, seqs) < comm_->size() || (last != 0 && last < comm_->size()))
        throw std::invalid_argument("TrainConfig: a minibatch of " + std::to_string(per) +
                                    " sequences (of " + std::to_string(seqs) +
                                    ") cannot be split over " + std::to_string(comm_->size()) +
                                    " processes: each needs at least one");
    }
  }
  if (config_.bc_expert_frames <= 0)
    config_.bc_expert_frames = std::max<int64_t>(1, c.bc_frames / 4);
  const int P = c.procs;
  envs_.resize(P);
  experts_.clear();
  for (int p = 0; p < P; ++p)
    experts_.emplace_back(c.bc_expert_seen_cells ? env::ExpertKnowledge::kSeenCells
                                                 : env::ExpertKnowledge::kFullGrid);
  episode_counter_.assign(P, 0);
  episode_return_.assign(P, 0.0);
  obs_.assign(static_cast<size_t>(P) * kObsBytes, 0);
  instr_.assign(static_cast<size_t>(P) * kMaxWords, 0);
  instr_len_.assign(P, 0);
  memory_.assign(static_cast<size_t>(P) * kMemorySize, 0.0f);
  mask_.assign(P, 1.0f);
  for (int p = 0; p < P; ++p) reset_env(p);
  batch_->resize(static_cast<int64_t>(P) * c.frames_per_proc, P);
  caches_.resize(c.recurrence);
}

Trainer::~Trainer() = default;

void Trainer::set_progress(int64_t frames, int64_t updates) {
  frames_ = frames;
  updates_ = updates;
  // Fresh episode seeds after a resume, distinct from the ones already used.
  for (int p = 0; p < config_.procs; ++p) {
    episode_counter_[p] = static_cast<uint64_t>(updates) << 20;
    reset_env(p);
  }
  std::fill(memory_.begin(), memory_.end(), 0.0f);
  std::fill(mask_.begin(), mask_.end(), 1.0f);
}

void Trainer::reset_env(int p) {
  level_->reset(envs_[p], episode_seed(config_.seed, p, episode_counter_[p]++));
  envs_[p].observe(obs_.data() + static_cast<size_t>(p) * kObsBytes);
  std::vector<int32_t> ids;
  vocab_.encode(envs_[p].mission(), ids);
  if (ids.empty() || ids.size() > static_cast<size_t>(kMaxWords)) {
    throw std::runtime_error("trainer: mission '" + envs_[p].mission() + "' has " +
                             std::to_string(ids.size()) + " words (1.." +
                             std::to_string(kMaxWords) + " supported)");
  }
  int32_t* dst = instr_.data() + static_cast<size_t>(p) * kMaxWords;
  std::fill(dst, dst + kMaxWords, 0);
  std::copy(ids.begin(), ids.end(), dst);
  instr_len_[p] = static_cast<int32_t>(ids.size());
  episode_return_[p] = 0.0;
}

UpdateStats Trainer::update() {
  UpdateStats st;
  const bool imitation = imitation_phase();
  st.imitation = imitation;
  adam_.config().lr = static_cast<float>(imitation ? config_.bc_lr : config_.lr);
  auto t0 = std::chrono::steady_clock::now();
  collect(imitation, st);
  compute_advantages();
  st.collect_seconds = seconds_since(t0);
  t0 = std::chrono::steady_clock::now();
  optimise(imitation, st);
  st.update_seconds = seconds_since(t0);
  frames_ += batch_->n;
  ++updates_;
  st.frames = frames_;
  st.updates = updates_;
  return st;
}

UpdateStats Trainer::collect_only(bool imitation) {
  UpdateStats st;
  st.imitation = imitation;
  collect(imitation, st);
  compute_advantages();
  st.frames = frames_;
  st.updates = updates_;
  return st;
}

UpdateStats Trainer::refit() {
  UpdateStats st;
  st.imitation = true;
  adam_.config().lr = static_cast<float>(config_.bc_lr);
  optimise(true, st);
  return st;
}

UpdateStats Trainer::measure_imitation(bool swap_instructions) {
  UpdateStats st;
  st.imitation = true;
  optimise(true, st, /*step=*/false, swap_instructions);
  return st;
}

// One train-mode forward of the P environments' current states into collect_cache_; the
// instructions are packed to the longest current mission into packed ([P, kMaxWords] room).
void Trainer::forward_current(std::vector<int32_t>& packed) {
  const int P = config_.procs;
  int L = 1;
  for (int p = 0; p < P; ++p) L = std::max(L, instr_len_[p]);
  for (int p = 0; p < P; ++p) {
    std::copy_n(instr_.data() + static_cast<size_t>(p) * kMaxWords, L,
                packed.data() + static_cast<size_t>(p) * L);
  }
  const StepInput in = StepInput::of(P, obs_.data(), packed.data(), instr_len_.data(), L,
                                     memory_.data(), mask_.data());
  model_.forward(in, collect_cache_, /*train=*/true);
}

void Trainer::collect(bool imitation, UpdateStats& st) {
  const int P = config_.procs, T = config_.frames_per_proc;
  Batch& b = *batch_;
  double beta = 0.0;
  if (imitation) {
    beta = 1.0 - static_cast<double>(frames_) / static_cast<double>(config_.bc_expert_frames);
    beta = std::clamp(beta, config_.bc_expert_floor, 1.0);
  }
  st.beta = beta;
  std::vector<int32_t> packed(static_cast<size_t>(P) * kMaxWords);
  std::vector<float> logp(static_cast<size_t>(P) * kNumActions);
  std::vector<int32_t> act(P), expert_act(P);
  std::vector<double> rewards(P);
  std::vector<uint8_t> done(P);
  std::vector<uint8_t> use_expert(P);
  for (int t = 0; t < T; ++t) {
    forward_current(packed);
    if (imitation) {
      model::parallel_for(P, 1, [&](int64_t p0, int64_t p1) {
        for (int64_t p = p0; p < p1; ++p) {
          expert_act[p] = static_cast<int32_t>(experts_[p].act(envs_[p]));
        }
      });
    }
    model::categorical_forward(model::TensorView(logp.data(), {P, kNumActions}), {}, {},
                               model::TensorView(collect_cache_.logits.data(), {P, kNumActions}),
                               {});
    for (int p = 0; p < P; ++p) {
      const float* lp = logp.data() + static_cast<size_t>(p) * kNumActions;
      int32_t a = model::categorical_sample(lp, kNumActions, rng_);
      if (imitation && config_.bc_greedy) a = model::categorical_argmax(lp, kNumActions);
      use_expert[p] = imitation && rng_.uniform_double() < beta;
      if (use_expert[p]) a = expert_act[p];
      act[p] = a;
      const int64_t k = static_cast<int64_t>(p) * T + t;
      std::memcpy(b.obs.data() + k * kObsBytes, obs_.data() + static_cast<size_t>(p) * kObsBytes,
                  kObsBytes);
      std::memcpy(b.instr.data() + k * kMaxWords,
                  instr_.data() + static_cast<size_t>(p) * kMaxWords, kMaxWords * sizeof(int32_t));
      b.instr_len[k] = instr_len_[p];
      std::memcpy(b.memory.data() + k * kMemorySize,
                  memory_.data() + static_cast<size_t>(p) * kMemorySize,
                  kMemorySize * sizeof(float));
      b.mask[k] = mask_[p];
      b.action[k] = a;
      b.expert[k] = imitation ? expert_act[p] : a;
      b.value[k] = collect_cache_.value[p];
      b.logp[k] = lp[a];
    }
    model::parallel_for(P, 1, [&](int64_t p0, int64_t p1) {
      for (int64_t p = p0; p < p1; ++p) {
        const env::StepResult r = envs_[p].step(static_cast<env::Action>(act[p]));
        rewards[p] = r.reward;
        done[p] = r.done();
        if (!r.done()) envs_[p].observe(obs_.data() + static_cast<size_t>(p) * kObsBytes);
      }
    });
    for (int p = 0; p < P; ++p) {
      const int64_t k = static_cast<int64_t>(p) * T + t;
      b.reward[k] = static_cast<float>(config_.reward_scale * rewards[p]);
      episode_return_[p] += rewards[p];
      std::memcpy(memory_.data() + static_cast<size_t>(p) * kMemorySize,
                  collect_cache_.memory_out.data() + static_cast<size_t>(p) * kMemorySize,
                  kMemorySize * sizeof(float));
      mask_[p] = done[p] ? 0.0f : 1.0f;
      if (done[p]) {
        const double ret = episode_return_[p];
        ++st.episodes;
        st.return_sum += ret;
        st.return_sq_sum += ret * ret;
        if (ret > 0.0) ++st.successes;
        reset_env(p);  // auto-reset: the next obs is the new episode's first
      }
    }
  }
  // Bootstrap value of the state after the last step.
  forward_current(packed);
  for (int p = 0; p < P; ++p) {
    b.next_value[p] = collect_cache_.value[p];
    b.next_mask[p] = mask_[p];
  }
}

// GAE per env, backwards in time (docs/design/skill-ppo.md §2.3).
void Trainer::compute_advantages() {
  const int P = config_.procs, T = config_.frames_per_proc;
  Batch& b = *batch_;
  const double g = config_.discount, lam = config_.gae_lambda;
  for (int p = 0; p < P; ++p) {
    double next_adv = 0.0;
    for (int t = T - 1; t >= 0; --t) {
      const int64_t k = static_cast<int64_t>(p) * T + t;
      const double nm = t < T - 1 ? b.mask[k + 1] : b.next_mask[p];
      const double nv = t < T - 1 ? b.value[k + 1] : b.next_value[p];
      const double na = t < T - 1 ? next_adv : 0.0;
      const double delta = b.reward[k] + g * nv * nm - b.value[k];
      const double adv = delta + g * lam * na * nm;
      b.advantage[k] = static_cast<float>(adv);
      b.ret[k] = static_cast<float>(b.value[k] + adv);
      next_adv = adv;
    }
  }
}

void Trainer::optimise(bool imitation, UpdateStats& st, bool step, bool swap_instr) {
  Batch& b = *batch_;
  const int R = config_.recurrence;
  const int64_t N = b.n;
  const int per_batch = (imitation ? config_.bc_batch_size : config_.batch_size) / R;
  const int epochs = !step ? 1 : imitation ? config_.bc_epochs : config_.epochs;
  std::vector<int64_t> starts;
  for (int64_t s = 0; s < N; s += R) starts.push_back(s);
  const int n_max = per_batch;
  std::vector<uint8_t> obs(static_cast<size_t>(n_max) * kObsBytes);
  std::vector<int32_t> instr(static_cast<size_t>(n_max) * kMaxWords), lens(n_max);
  std::vector<float> mask(n_max), mem0(static_cast<size_t>(n_max) * kMemorySize);
  std::vector<std::vector<float>> dlogits(R), dvalue(R);
  std::vector<float> dmem_a(static_cast<size_t>(n_max) * kMemorySize),
      dmem_b(static_cast<size_t>(n_max) * kMemorySize);
  std::vector<int32_t> act(n_max);
  std::vector<float> logp(static_cast<size_t>(n_max) * kNumActions), ent(n_max), dlp(n_max),
      dent(n_max);
  const double c_h = config_.entropy_coef;
  const double c_v = imitation ? config_.bc_value_coef : config_.value_loss_coef;
  const double eps = config_.clip_eps;
  model_.set_critic_trunk_gradient(!(imitation && config_.bc_critic_detached));
  // Data parallel: every process collected the same batch; each minibatch's sequences are
  // split over the processes (j = rank, rank + P, ...), BatchNorm runs over all of them, and
  // the gradients and loss sums are added before the identical steps.
  const bool shared = step && comm_ && comm_->size() > 1;
  const int procs = shared ? comm_->size() : 1, me = shared ? comm_->rank() : 0;
  const model::CrossProcessSum across = [this](std::span<double> v) { comm_->sum(v); };
  if (shared) model_.set_cross_process_sum(&across);
  int steps = 0;
  int64_t labelled = 0, correct = 0;
  for (int epoch = 0; epoch < epochs; ++epoch) {
    // Random permutation of the sequence starts (Fisher-Yates with our generator).
    for (size_t i = starts.size(); i > 1; --i) {
      std::swap(starts[i - 1], starts[rng_.below(i)]);
    }
    for (size_t g0 = 0; g0 < starts.size(); g0 += per_batch) {
      const int n = static_cast<int>(std::min<size_t>(per_batch, starts.size() - g0));
      std::vector<int> js;  // this process's sequences of the minibatch
      for (int j = me; j < n; j += procs) js.push_back(j);
      const int nl = static_cast<int>(js.size());
      for (int jj = 0; jj < nl; ++jj) {
        std::memcpy(mem0.data() + static_cast<size_t>(jj) * kMemorySize,
                    b.memory.data() + starts[g0 + js[jj]] * kMemorySize,
                    kMemorySize * sizeof(float));
      }
      double pol_sum = 0.0, val_sum = 0.0, ent_sum = 0.0, bc_sum = 0.0;
      int64_t group_labelled = 0, group_correct = 0;
      const double w = 1.0 / (static_cast<double>(R) * n);
      for (int i = 0; i < R; ++i) {
        int L = 1;
        for (int j = 0; j < n; ++j) {
          const int64_t k = starts[g0 + j] + i;
          L = std::max(L, b.instr_len[k]);
        }
        for (int j = 0; j < nl; ++j) {
          const int64_t k = starts[g0 + js[j]] + i;
          // Diagnostic only: the instruction of the next sequence of the minibatch.
          const int64_t ki = swap_instr ? starts[g0 + (js[j] + 1) % n] + i : k;
          std::memcpy(obs.data() + static_cast<size_t>(j) * kObsBytes, b.obs.data() + k * kObsBytes,
                      kObsBytes);
          std::copy_n(b.instr.data() + ki * kMaxWords, L,
                      instr.data() + static_cast<size_t>(j) * L);
          lens[j] = b.instr_len[ki];
          mask[j] = b.mask[k];
        }
        const StepInput in =
            StepInput::of(nl, obs.data(), instr.data(), lens.data(), L,
                          i == 0 ? mem0.data() : caches_[i - 1].memory_out.data(), mask.data());
        StepCache& c = caches_[i];
        model_.forward(in, c, /*train=*/true);
        dlogits[i].assign(static_cast<size_t>(nl) * kNumActions, 0.0f);
        dvalue[i].assign(nl, 0.0f);
        const model::TensorView logp_v(logp.data(), {nl, kNumActions});
        model::categorical_forward(logp_v, {}, model::TensorView(ent.data(), {nl}),
                                   model::TensorView(c.logits.data(), {nl, kNumActions}), {});
        for (int j = 0; j < nl; ++j) {
          const int64_t k = starts[g0 + js[j]] + i;
          const float* lp = logp.data() + static_cast<size_t>(j) * kNumActions;
          ent_sum += ent[j];
          double d_lp = 0.0;  // dL / dlog pi(a)
          int a;
          if (imitation) {
            a = b.expert[k];
            bc_sum += -lp[a];
            d_lp = -w;
            ++group_labelled;
            if (model::categorical_argmax(lp, kNumActions) == a) ++group_correct;
          } else {
            a = b.action[k];
            const double ratio = std::exp(static_cast<double>(lp[a]) - b.logp[k]);
            const double A = b.advantage[k];
            const double s1 = ratio * A;
            const double s2 = std::clamp(ratio, 1.0 - eps, 1.0 + eps) * A;
            pol_sum += -std::min(s1, s2);
            const bool clipped = (A > 0 && ratio > 1.0 + eps) || (A < 0 && ratio < 1.0 - eps);
            d_lp = clipped ? 0.0 : -A * ratio * w;
          }
          act[j] = a;
          dlp[j] = static_cast<float>(d_lp);
          // The entropy bonus -c_H H.
          dent[j] = imitation ? 0.0f : static_cast<float>(-c_h * w);
          // Value loss, clipped around the collection-time value.
          const double V = c.value[j], Vold = b.value[k], Ret = b.ret[k];
          const double vc = Vold + std::clamp(V - Vold, -eps, eps);
          const double l1 = (V - Ret) * (V - Ret), l2 = (vc - Ret) * (vc - Ret);
          val_sum += std::max(l1, l2);
          dvalue[i][j] = static_cast<float>(l1 >= l2 ? c_v * w * 2.0 * (V - Ret) : 0.0);
        }
        model::categorical_backward(model::TensorView(dlogits[i].data(), {nl, kNumActions}),
                                    model::TensorView(dlp.data(), {nl}),
                                    model::TensorView(dent.data(), {nl}), logp_v,
                                    std::span<const int32_t>(act.data(), nl));
      }
      if (shared) {
        double sums[6] = {pol_sum,
                          val_sum,
                          ent_sum,
                          bc_sum,
                          static_cast<double>(group_labelled),
                          static_cast<double>(group_correct)};
        comm_->sum(sums);
        pol_sum = sums[0], val_sum = sums[1], ent_sum = sums[2], bc_sum = sums[3];
        group_labelled = static_cast<int64_t>(sums[4]);
        group_correct = static_cast<int64_t>(sums[5]);
      }
      labelled += group_labelled;
      correct += group_correct;
      const double denom = static_cast<double>(R) * n;
      st.policy_loss += pol_sum / denom;
      st.value_loss += val_sum / denom;
      st.entropy += ent_sum / denom;
      st.bc_loss += bc_sum / denom;
      ++steps;
      if (!step) continue;
      model_.params().zero_grad();
      std::fill(dmem_a.begin(), dmem_a.begin() + static_cast<size_t>(nl) * kMemorySize, 0.0f);
      for (int i = R - 1; i >= 0; --i) {
        std::fill(dmem_b.begin(), dmem_b.begin() + static_cast<size_t>(nl) * kMemorySize, 0.0f);
        model_.backward(caches_[i], dlogits[i].data(), dvalue[i].data(),
                        i < R - 1 ? dmem_a.data() : nullptr, i > 0 ? dmem_b.data() : nullptr);
        std::swap(dmem_a, dmem_b);
      }
      if (shared) comm_->sum(std::span<float>(model_.params().grads(), model_.params().size()));
      st.grad_norm += model::clip_grad_norm(model_.params(), config_.max_grad_norm);
      adam_.step();
      model_.params_changed();
    }
  }
  if (steps > 0) {
    st.policy_loss /= steps;
    st.value_loss /= steps;
    st.entropy /= steps;
    st.bc_loss /= steps;
    st.grad_norm /= steps;
  }
  model_.set_critic_trunk_gradient(true);
  model_.set_cross_process_sum(nullptr);
  st.bc_accuracy = labelled > 0 ? static_cast<double>(correct) / labelled : 0.0;
}

}  // namespace vlmhrl::skills
