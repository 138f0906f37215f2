#include "vlmhrl/skills/evaluate.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <vector>

#include "vlmhrl/env/env.h"
#include "vlmhrl/env/levels.h"
#include "vlmhrl/model/ops/categorical.h"
#include "vlmhrl/model/rng.h"
#include "vlmhrl/model/threads.h"

namespace vlmhrl::skills {

uint64_t eval_seed(uint64_t seed, int episode) {
  uint64_t s =
      (seed + 0xE7A1000000000000ull) * 0xD1B54A32D192ED03ull + static_cast<uint64_t>(episode);
  return model::splitmix64(s) | (1ull << 63);
}

EvalResult evaluate(ACModel& model, Vocab& vocab, std::string_view level_name, int episodes,
                    uint64_t seed, int batch, bool sample, bool batch_stats) {
  if (episodes < 1 || batch < 1) {
    throw std::invalid_argument("evaluate: episodes " + std::to_string(episodes) + " and batch " +
                                std::to_string(batch) + " must be positive");
  }
  const auto level = env::make_level(level_name);
  const int B = std::min(batch, episodes);
  std::vector<env::Env> envs(B);
  std::vector<int> episode_of(B, -1);
  std::vector<double> ret(B, 0.0);
  std::vector<uint8_t> obs(static_cast<size_t>(B) * kObsBytes);
  std::vector<std::vector<int32_t>> words(B);
  std::vector<float> memory(static_cast<size_t>(B) * kMemorySize, 0.0f), mask(B, 0.0f);
  std::vector<int32_t> act(B), packed, lens;
  std::vector<float> logp;  // [n,7] when sampling
  std::vector<uint8_t> done(B);
  std::vector<double> rewards(B);
  StepCache cache;
  model::Rng rng(seed ^ 0xA5A5A5A5ull);
  std::vector<float> saved_buffers;
  if (batch_stats) {
    saved_buffers.assign(model.buffers().data(), model.buffers().data() + model.buffers().size());
  }
  int next = 0, finished = 0, successes = 0, failed_at_step_limit = 0, failed_early = 0;
  double rsum = 0.0, rsq = 0.0, steps_sum = 0.0;
  auto start = [&](int slot) {
    episode_of[slot] = next;
    level->reset(envs[slot], eval_seed(seed, next));
    ++next;
    envs[slot].observe(obs.data() + static_cast<size_t>(slot) * kObsBytes);
    words[slot].clear();
    vocab.encode(envs[slot].mission(), words[slot]);
    ret[slot] = 0.0;
    mask[slot] = 0.0f;  // fresh memory
  };
  std::vector<int> active;
  for (int s = 0; s < B; ++s) start(s);
  while (finished < episodes) {
    active.clear();
    for (int s = 0; s < B; ++s) {
      if (episode_of[s] >= 0) active.push_back(s);
    }
    const int n = static_cast<int>(active.size());
    int L = 1;
    for (int s : active) L = std::max(L, static_cast<int>(words[s].size()));
    packed.assign(static_cast<size_t>(n) * L, 0);
    lens.resize(n);
    std::vector<uint8_t> obs_b(static_cast<size_t>(n) * kObsBytes);
    std::vector<float> mem_b(static_cast<size_t>(n) * kMemorySize), mask_b(n);
    for (int j = 0; j < n; ++j) {
      const int s = active[j];
      std::copy(words[s].begin(), words[s].end(), packed.begin() + static_cast<size_t>(j) * L);
      lens[j] = static_cast<int32_t>(words[s].size());
      std::copy_n(obs.data() + static_cast<size_t>(s) * kObsBytes, kObsBytes,
                  obs_b.data() + static_cast<size_t>(j) * kObsBytes);
      std::copy_n(memory.data() + static_cast<size_t>(s) * kMemorySize, kMemorySize,
                  mem_b.data() + static_cast<size_t>(j) * kMemorySize);
      mask_b[j] = mask[s];
    }
    const StepInput in =
        StepInput::of(n, obs_b.data(), packed.data(), lens.data(), L, mem_b.data(), mask_b.data());
    model.forward(in, cache, /*train=*/batch_stats);
    if (sample) {
      logp.resize(static_cast<size_t>(n) * kNumActions);
      model::categorical_forward(model::TensorView(logp.data(), {n, kNumActions}), {}, {},
                                 model::TensorView(cache.logits.data(), {n, kNumActions}), {});
    }
    for (int j = 0; j < n; ++j) {
      const size_t row = static_cast<size_t>(j) * kNumActions;
      act[j] = sample ? model::categorical_sample(logp.data() + row, kNumActions, rng)
                      : model::categorical_argmax(cache.logits.data() + row, kNumActions);
    }
    model::parallel_for(n, 4, [&](int64_t j0, int64_t j1) {
      for (int64_t j = j0; j < j1; ++j) {
        const int s = active[j];
        const env::StepResult r = envs[s].step(static_cast<env::Action>(act[j]));
        rewards[j] = r.reward;
        done[j] = r.done();
        if (!r.done()) envs[s].observe(obs.data() + static_cast<size_t>(s) * kObsBytes);
      }
    });
    for (int j = 0; j < n; ++j) {
      const int s = active[j];
      ret[s] += rewards[j];
      std::copy_n(cache.memory_out.data() + static_cast<size_t>(j) * kMemorySize, kMemorySize,
                  memory.data() + static_cast<size_t>(s) * kMemorySize);
      mask[s] = 1.0f;
      if (done[j]) {
        ++finished;
        rsum += ret[s];
        rsq += ret[s] * ret[s];
        if (ret[s] > 0.0) {
          ++successes;
        } else if (envs[s].step_count() >= envs[s].max_steps()) {  // the env's truncation
          ++failed_at_step_limit;
        } else {
          ++failed_early;
        }
        steps_sum += envs[s].step_count();
        if (next < episodes) {
          start(s);
        } else {
          episode_of[s] = -1;
        }
      }
    }
  }
  if (batch_stats) {
    std::copy(saved_buffers.begin(), saved_buffers.end(), model.buffers().data());
  }
  EvalResult r;
  r.episodes = episodes;
  r.success_rate = static_cast<double>(successes) / episodes;
  r.return_mean = rsum / episodes;
  r.return_std = std::sqrt(std::max(0.0, rsq / episodes - r.return_mean * r.return_mean));
  r.steps_mean = steps_sum / episodes;
  r.failed_at_step_limit = failed_at_step_limit;
  r.failed_early = failed_early;
  return r;
}

}  // namespace vlmhrl::skills
