// The whole Flamingo policy at tiny sizes: whole-model gradients, the text path at gates 0,
// incremental == full recompute, rollout == update with running BatchNorm statistics, LM
// modes (FROZEN_ALL leaves the LM bit-identical), checkpoints and config JSON.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <thread>
#include <vector>

#include "gradcheck.h"
#include "vlmhrl/model/flamingo/policy.h"
#include "vlmhrl/model/ops/categorical.h"
#include "vlmhrl/model/optim.h"
#include "vlmhrl/model/safetensors.h"

namespace vlmhrl::model {
namespace {

using testing::GradcheckOptions;

FlamingoConfig tiny_config() {
  FlamingoConfig c;
  c.lm.n_layer = 3;
  c.lm.n_embd = 16;
  c.lm.n_head = 2;
  c.lm.vocab_size = 40;
  c.lm.n_positions = 64;
  c.vision.width = 8;
  c.vision.bow_max_value = 12;
  c.resampler.depth = 1;
  c.resampler.heads = 2;
  c.resampler.dim_head = 8;
  c.resampler.num_latents = 4;
  c.resampler.num_media_embeds = 8;
  c.resampler.ff_mult = 2;
  c.xattn.every = 2;  // after blocks 0 and 2
  c.xattn.heads = 2;
  c.xattn.dim_head = 8;
  c.xattn.ff_mult = 2;
  c.heads.num_actions = 6;
  c.heads.hidden = 8;
  return c;
}

// A history of three segments: prefix with one image, then two subgoals with two images each.
struct TinyEpisode {
  std::vector<int32_t> ids;
  std::vector<uint8_t> ml;
  std::vector<int32_t> decisions;
  std::vector<uint8_t> images;      // M * 147
  std::vector<size_t> segment_end;  // token count after each segment
  int64_t M = 0;
  FlamingoEpisode view(std::span<const uint8_t> mask = {}) const {
    return {ids, ml, decisions, mask};
  }
};

TinyEpisode make_episode(uint64_t seed, int64_t image_bytes = 147, int max_value = 12) {
  Rng rng(seed);
  TinyEpisode e;
  const auto segment = [&](int text_before, int images, int text_after) {
    for (int k = 0; k < text_before; ++k) {
      e.ids.push_back(static_cast<int32_t>(rng.below(40)));
      e.ml.push_back(0);
    }
    for (int k = 0; k < images; ++k) {
      e.ids.push_back(static_cast<int32_t>(rng.below(40)));
      e.ml.push_back(1);
    }
    for (int k = 0; k < text_after; ++k) {
      e.ids.push_back(static_cast<int32_t>(rng.below(40)));
      e.ml.push_back(0);
    }
    e.decisions.push_back(static_cast<int32_t>(e.ids.size() - 1));
    e.segment_end.push_back(e.ids.size());
    e.M += images;
  };
  segment(5, 1, 3);
  segment(4, 2, 3);
  segment(3, 2, 2);
  e.images.resize(static_cast<size_t>(e.M * image_bytes));
  for (auto& b : e.images) b = static_cast<uint8_t>(rng.below(max_value));
  return e;
}

std::vector<int32_t> iota_index(int64_t n) {
  std::vector<int32_t> v(static_cast<size_t>(n));
  for (int64_t i = 0; i < n; ++i) v[i] = static_cast<int32_t>(i);
  return v;
}

void set_gates(FlamingoPolicy& p, float attn, float ff) {
  for (const auto& g : p.xattn()) {
    p.params().value(g.attn_gate()).data[0] = attn;
    p.params().value(g.ff_gate()).data[0] = ff;
  }
}

// The PPO-like scalar used by the gradient tests: sum_k cl_k logp(a_k) + ch_k H_k + cv_k V_k.
struct LossWeights {
  std::vector<int32_t> actions = {1, 4, 2};
  std::vector<float> cl = {0.8f, -0.5f, 1.1f}, ch = {0.3f, -0.6f, 0.2f}, cv = {0.9f, 0.4f, -0.7f};
};

// dlogits of sum cl logp(a) + ch H by the engine's one categorical backward (the PPO update's).
void head_grad(TensorView dlogits, const LossWeights& w, TensorView logp) {
  std::vector<float> cl = w.cl, ch = w.ch;
  const int64_t K = logp.dim(0);
  categorical_backward(dlogits, TensorView(cl.data(), {K}), TensorView(ch.data(), {K}), logp,
                       w.actions);
}

double episode_loss(FlamingoPolicy& p, const TinyEpisode& e, Arena& arena, const LossWeights& w,
                    std::span<const uint8_t> mask = {}) {
  arena.reset();
  FlamingoEncodePass ep;
  const auto index = iota_index(e.M);
  TensorView lat = p.encode_images(ep, e.images, index, arena);
  FlamingoEpisodePass pass;
  const FlamingoOutputs o = p.forward(pass, e.view(mask), lat, arena);
  const int64_t A = o.logp.dim(1);
  double l = 0.0;
  for (size_t k = 0; k < w.actions.size(); ++k)
    l += w.cl[k] * o.logp.data[k * A + w.actions[k]] + w.ch[k] * o.entropy.data[k] +
         w.cv[k] * o.value.data[k];
  return l;
}

// Fills the parameter gradients of episode_loss.
void episode_grad(FlamingoPolicy& p, const TinyEpisode& e, Arena& arena, const LossWeights& w,
                  std::span<const uint8_t> mask = {}, bool zero = true) {
  arena.reset();
  if (zero) p.params().zero_grad();
  FlamingoEncodePass ep;
  const auto index = iota_index(e.M);
  TensorView lat = p.encode_images(ep, e.images, index, arena);
  FlamingoEpisodePass pass;
  const FlamingoOutputs o = p.forward(pass, e.view(mask), lat, arena);
  TensorView dlogits = arena.alloc_zero({o.logp.dim(0), o.logp.dim(1)});
  head_grad(dlogits, w, o.logp);
  std::vector<float> dv = w.cv;
  TensorView dlat = arena.alloc_zero({lat.dim(0), lat.dim(1), lat.dim(2)});
  p.backward(pass, dlogits, TensorView(dv.data(), {3}), dlat, arena);
  p.encode_backward(ep, dlat, arena);
}

TEST(FlamingoPolicy, WholeModelGradientsMatchFiniteDifferences) {
  for (const MediaMode mode : {MediaMode::kAllPrevious, MediaMode::kOnlyImmediate}) {
    FlamingoConfig c = tiny_config();
    c.xattn.media_mode = mode;
    FlamingoPolicy p(c, 7);
    set_gates(p, 0.6f, -0.5f);
    // BatchNorm shifts keep ReLU pre-activations away from 0 (finite differences and kinks).
    for (const char* n : {"vision.bn1.bias", "vision.bn2.bias"})
      init_constant(p.params().value(p.params().at(n)), 2.5f);
    const TinyEpisode e = make_episode(3);
    const std::vector<uint8_t> mask = {1, 1, 1, 0, 1, 1};
    const LossWeights w;
    Arena arena;
    episode_grad(p, e, arena, w, mask);
    const auto loss = [&] { return episode_loss(p, e, arena, w, mask); };
    GradcheckOptions opt;
    opt.step = 3e-3;
    opt.atol = 3e-3;
    opt.rtol = 3e-2;
    opt.max_checks = 6;
    ParamStore& s = p.params();
    for (size_t id = 0; id < s.count(); ++id) {
      const auto i = static_cast<ParamStore::Id>(id);
      EXPECT_GRADCHECK(testing::gradcheck(s.info(i).name, loss, s.value(i).data,
                                          static_cast<size_t>(s.info(i).numel),
                                          s.grad_storage(i).data, opt));
    }
  }
}

TEST(FlamingoPolicy, GatesAtZeroGiveTheBareLanguageModel) {
  FlamingoPolicy p(tiny_config(), 11);
  const TinyEpisode e = make_episode(5), other = make_episode(6);
  Arena arena;
  FlamingoEncodePass ep, ep2;
  const auto index = iota_index(e.M);
  TensorView lat = p.encode_images(ep, e.images, index, arena);
  TensorView lat2 = p.encode_images(ep2, other.images, index, arena);
  FlamingoEpisodePass pass, pass2;
  TensorView h = p.hidden(pass, e.ids, e.ml, lat, arena);
  TensorView h2 = p.hidden(pass2, e.ids, e.ml, lat2, arena);
  Gpt2Pass gp;
  TensorView ref = p.lm().forward(gp, e.ids, arena);
  ASSERT_EQ(h.numel(), ref.numel());
  for (int64_t k = 0; k < ref.numel(); ++k) {
    ASSERT_EQ(h.data[k], ref.data[k]) << k;
    ASSERT_EQ(h2.data[k], ref.data[k]) << k;
  }
  // With open gates the images matter.
  set_gates(p, 0.5f, 0.5f);
  FlamingoEpisodePass pass3;
  TensorView h3 = p.hidden(pass3, e.ids, e.ml, lat, arena);
  double diff = 0.0;
  for (int64_t k = 0; k < ref.numel(); ++k)
    diff = std::max(diff, double(std::abs(h3.data[k] - ref.data[k])));
  EXPECT_GT(diff, 1e-3);
}

class FlamingoIncremental : public ::testing::TestWithParam<MediaMode> {};

TEST_P(FlamingoIncremental, EqualsFullRecompute) {
  FlamingoConfig c = tiny_config();
  c.xattn.media_mode = GetParam();
  c.vision.bn_mode = BnMode::kRunningStats;
  FlamingoPolicy p(c, 13);
  set_gates(p, 0.7f, 0.4f);
  const TinyEpisode e = make_episode(8);
  const std::vector<uint8_t> mask = {1, 0, 1, 1, 1, 1};
  Arena arena, full_arena;
  // Full recompute on the final history, all images in one batch.
  FlamingoEncodePass ep;
  const auto index = iota_index(e.M);
  TensorView lat = p.encode_images(ep, e.images, index, full_arena);
  FlamingoEpisodePass pass;
  const FlamingoOutputs full = p.forward(pass, e.view(mask), lat, full_arena);
  FlamingoEpisodeState st = p.make_state(64, 8);
  size_t t0 = 0;
  int64_t m0 = 0;
  double max_diff = 0.0;
  for (size_t k = 0; k < e.segment_end.size(); ++k) {
    const size_t t1 = e.segment_end[k];
    std::span<const uint8_t> ml(e.ml.data() + t0, t1 - t0);
    const int64_t m = std::count(ml.begin(), ml.end(), 1);
    std::span<const uint8_t> imgs(e.images.data() + m0 * 147, static_cast<size_t>(m * 147));
    arena.reset();
    const FlamingoOutputs inc =
        p.extend(st, imgs, std::span<const int32_t>(e.ids.data() + t0, t1 - t0), ml, mask, arena);
    for (int a = 0; a < 6; ++a)
      max_diff = std::max(max_diff, double(std::abs(inc.logp.data[a] - full.logp.data[k * 6 + a])));
    max_diff = std::max(max_diff, double(std::abs(inc.value.data[0] - full.value.data[k])));
    max_diff = std::max(max_diff, double(std::abs(inc.entropy.data[0] - full.entropy.data[k])));
    EXPECT_EQ(std::exp(inc.logp.data[1]), 0.0f);
    t0 = t1;
    m0 += m;
  }
  EXPECT_LT(max_diff, 1e-4);
  EXPECT_EQ(st.tokens(), static_cast<int64_t>(e.ids.size()));
  EXPECT_EQ(st.num_media, e.M);
  // The state refuses what does not fit.
  FlamingoEpisodeState small = p.make_state(8, 8);
  arena.reset();
  EXPECT_THROW(p.extend(small, {}, std::span<const int32_t>(e.ids.data(), 9),
                        std::span<const uint8_t>(e.ml.data(), 9), {}, arena),
               std::invalid_argument);
}

// Serving: several threads extend their own episode states through one const policy.
TEST(FlamingoPolicy, ConcurrentIncrementalCallsMatchSequentialOnes) {
  FlamingoConfig c = tiny_config();
  c.vision.bn_mode = BnMode::kRunningStats;
  const FlamingoPolicy p(c, 31);
  const_cast<FlamingoPolicy&>(p).params().value(p.xattn()[0].attn_gate()).data[0] = 0.6f;
  const int kEpisodes = 4;
  std::vector<TinyEpisode> eps;
  for (int k = 0; k < kEpisodes; ++k) eps.push_back(make_episode(40 + k));
  const auto run = [&](const TinyEpisode& e, std::vector<float>& out) {
    Arena arena;
    FlamingoEpisodeState st = p.make_state(64, 8);
    size_t t0 = 0;
    int64_t m0 = 0;
    for (const size_t t1 : e.segment_end) {
      std::span<const uint8_t> ml(e.ml.data() + t0, t1 - t0);
      const int64_t m = std::count(ml.begin(), ml.end(), 1);
      arena.reset();
      const FlamingoOutputs o =
          p.extend(st, {e.images.data() + m0 * 147, static_cast<size_t>(m * 147)},
                   {e.ids.data() + t0, t1 - t0}, ml, {}, arena);
      out.insert(out.end(), o.logp.data, o.logp.data + 6);
      out.push_back(o.value.data[0]);
      t0 = t1;
      m0 += m;
    }
  };
  std::vector<std::vector<float>> seq(kEpisodes), par(kEpisodes);
  for (int k = 0; k < kEpisodes; ++k) run(eps[k], seq[k]);
  std::vector<std::thread> threads;
  for (int k = 0; k < kEpisodes; ++k) threads.emplace_back([&, k] { run(eps[k], par[k]); });
  for (auto& t : threads) t.join();
  for (int k = 0; k < kEpisodes; ++k) EXPECT_EQ(seq[k], par[k]) << k;
}

INSTANTIATE_TEST_SUITE_P(Modes, FlamingoIncremental,
                         ::testing::Values(MediaMode::kAllPrevious, MediaMode::kOnlyImmediate));

// Rollout: at each decision, the history so far with its images encoded so far (one batch
// per call, as a rollout without a cache would do). Update: one forward on the final history.
double rollout_update_gap(BnMode bn) {
  FlamingoConfig c = tiny_config();
  c.vision.bn_mode = bn;
  FlamingoPolicy p(c, 17);
  set_gates(p, 0.8f, 0.5f);
  const TinyEpisode e = make_episode(9);
  Arena arena;
  FlamingoEncodePass ep;
  TensorView lat = p.encode_images(ep, e.images, iota_index(e.M), arena);
  FlamingoEpisodePass pass;
  const FlamingoOutputs upd = p.forward(pass, e.view(), lat, arena);
  double gap = 0.0;
  int64_t m = 0;
  for (size_t k = 0; k < e.segment_end.size(); ++k) {
    const size_t T = e.segment_end[k];
    m += std::count(e.ml.begin() + (k ? e.segment_end[k - 1] : 0), e.ml.begin() + T, 1);
    FlamingoEncodePass ep2;
    TensorView l2 = p.encode_images(
        ep2, std::span<const uint8_t>(e.images.data(), static_cast<size_t>(m * 147)), iota_index(m),
        arena);
    FlamingoEpisodePass p2;
    const int32_t dec = e.decisions[k];
    const FlamingoOutputs r = p.forward(p2,
                                        {std::span<const int32_t>(e.ids.data(), T),
                                         std::span<const uint8_t>(e.ml.data(), T),
                                         std::span<const int32_t>(&dec, 1),
                                         {}},
                                        l2, arena);
    for (int a = 0; a < 6; ++a)
      gap = std::max(gap, double(std::abs(r.logp.data[a] - upd.logp.data[k * 6 + a])));
  }
  return gap;
}

TEST(FlamingoPolicy, RunningStatsMakeRolloutEqualUpdate) {
  EXPECT_LT(rollout_update_gap(BnMode::kRunningStats), 1e-5);
  // With batch statistics the rollout's smaller batches normalise differently.
  EXPECT_GT(rollout_update_gap(BnMode::kBatchStats), 1e-4);
}

std::filesystem::path temp_path(const std::string& name) {
  return std::filesystem::temp_directory_path() /
         ("vlmhrl_flamingo_" + std::to_string(::getpid()) + "_" + name);
}

std::vector<float> snapshot(ParamStore& s, bool lm) {
  std::vector<float> v;
  for (size_t id = 0; id < s.count(); ++id) {
    const auto i = static_cast<ParamStore::Id>(id);
    if (s.info(i).name.starts_with("lm.") != lm) continue;
    const TensorView t = s.value(i);
    v.insert(v.end(), t.data, t.data + t.numel());
  }
  return v;
}

// Two Adam steps on the loss of one episode (the first step opens the gates, the second then
// reaches the cross-attention, the resampler and the vision encoder).
void train_two_steps(FlamingoPolicy& p) {
  const TinyEpisode e = make_episode(21);
  Arena arena;
  Adam adam(p.params(), AdamConfig{1e-2f});
  for (int step = 0; step < 2; ++step) {
    episode_grad(p, e, arena, LossWeights{});
    adam.step();
  }
}

TEST(FlamingoPolicy, LmModes) {
  const FlamingoConfig base = tiny_config();
  const auto ckpt = temp_path("gpt2.safetensors");
  {
    Gpt2 g(base.lm);
    Rng rng(99);
    g.init_random(rng);
    save_gpt2(ckpt, g);
  }
  const SafetensorsFile gf = SafetensorsFile::open(ckpt);
  const std::vector<float> wte = gf.read_f32("wte.weight");

  FlamingoConfig frozen = base;
  frozen.lm_mode = LmMode::kFrozenAll;
  auto pf = FlamingoPolicy::create(frozen, ckpt, 5);
  ParamStore& s = pf->params();
  const TensorView lwte = s.value(s.at("lm.wte.weight"));
  ASSERT_EQ(std::memcmp(lwte.data, wte.data(), wte.size() * sizeof(float)), 0);
  EXPECT_EQ(s.num_parameters(true), s.num_parameters(false) - pf->num_parameters("lm."));
  const std::vector<float> lm0 = snapshot(s, true), rest0 = snapshot(s, false);
  std::vector<std::vector<float>> before;
  for (size_t id = 0; id < s.count(); ++id) {
    const TensorView t = s.value(static_cast<ParamStore::Id>(id));
    before.emplace_back(t.data, t.data + t.numel());
  }
  train_two_steps(*pf);
  const std::vector<float> lm1 = snapshot(s, true);
  ASSERT_EQ(lm0.size(), lm1.size());
  EXPECT_EQ(std::memcmp(lm0.data(), lm1.data(), lm0.size() * sizeof(float)), 0);
  for (size_t id = 0; id < s.count(); ++id) {
    const auto i = static_cast<ParamStore::Id>(id);
    if (s.info(i).name.starts_with("lm.")) continue;
    const TensorView t = s.value(i);
    EXPECT_NE(std::memcmp(t.data, before[id].data(), before[id].size() * sizeof(float)), 0)
        << s.info(i).name << " did not change";
  }

  FlamingoConfig tune = base;
  tune.lm_mode = LmMode::kTuneAll;
  auto pt = FlamingoPolicy::create(tune, ckpt, 5);
  const std::vector<float> t0 = snapshot(pt->params(), true);
  EXPECT_EQ(pt->params().num_parameters(true), pt->params().num_parameters(false));
  train_two_steps(*pt);
  const std::vector<float> t1 = snapshot(pt->params(), true);
  EXPECT_NE(std::memcmp(t0.data(), t1.data(), t0.size() * sizeof(float)), 0);

  EXPECT_THROW(FlamingoPolicy::create(tune, {}, 5), std::invalid_argument);
  std::filesystem::remove(ckpt);
}

// A minibatch encoded in one call and sliced per episode gives each episode's outputs, and its
// gradient is the sum of the episodes' gradients (running statistics: images independent).
TEST(FlamingoPolicy, MinibatchSlicesMatchSeparateEpisodes) {
  FlamingoConfig c = tiny_config();
  c.vision.bn_mode = BnMode::kRunningStats;
  FlamingoPolicy p(c, 37);
  set_gates(p, 0.5f, -0.3f);
  const TinyEpisode e0 = make_episode(51), e1 = make_episode(52);
  const LossWeights w;
  ParamStore& s = p.params();
  Arena arena;
  episode_grad(p, e0, arena, w);
  std::vector<float> sum(s.grads(), s.grads() + s.size());
  episode_grad(p, e1, arena, w);
  for (size_t k = 0; k < sum.size(); ++k) sum[k] += s.grads()[k];
  std::vector<float> separate_logp;
  for (const TinyEpisode* e : {&e0, &e1}) {
    arena.reset();
    FlamingoEncodePass ep;
    FlamingoEpisodePass pass;
    const FlamingoOutputs o =
        p.forward(pass, e->view(), p.encode_images(ep, e->images, iota_index(e->M), arena), arena);
    separate_logp.insert(separate_logp.end(), o.logp.data, o.logp.data + o.logp.numel());
  }
  arena.reset();
  s.zero_grad();
  std::vector<uint8_t> images = e0.images;
  images.insert(images.end(), e1.images.begin(), e1.images.end());
  std::vector<int32_t> index = iota_index(e0.M);
  const auto i1 = iota_index(e1.M);
  index.insert(index.end(), i1.begin(), i1.end());
  FlamingoEncodePass enc;
  TensorView lat = p.encode_images(enc, images, index, arena);
  TensorView dlat = arena.alloc_zero({lat.dim(0), lat.dim(1), lat.dim(2)});
  FlamingoEpisodePass passes[2];
  int64_t r = 0, k = 0;
  for (int e = 0; e < 2; ++e) {
    const TinyEpisode& x = e == 0 ? e0 : e1;
    const FlamingoOutputs o = p.forward(passes[e], x.view(), latents_slice(lat, r, x.M), arena);
    for (int64_t j = 0; j < o.logp.numel(); ++j, ++k)
      EXPECT_NEAR(o.logp.data[j], separate_logp[k], 1e-5);
    TensorView dlogits = arena.alloc_zero({o.logp.dim(0), o.logp.dim(1)});
    head_grad(dlogits, w, o.logp);
    std::vector<float> dv = w.cv;
    p.backward(passes[e], dlogits, TensorView(dv.data(), {3}), latents_slice(dlat, r, x.M), arena);
    r += x.M;
  }
  p.encode_backward(enc, dlat, arena);
  double max_err = 0.0, max_ref = 0.0;
  for (size_t j = 0; j < sum.size(); ++j) {
    max_err = std::max(max_err, double(std::abs(s.grads()[j] - sum[j])));
    max_ref = std::max(max_ref, double(std::abs(sum[j])));
  }
  EXPECT_GT(max_ref, 0.0);
  EXPECT_LT(max_err, 1e-4 * max_ref);
}

TEST(FlamingoPolicy, ZeroGradClearsEveryTrainableGradient) {
  FlamingoPolicy p(tiny_config(), 29);
  set_gates(p, 0.5f, 0.5f);
  const TinyEpisode e = make_episode(12);
  Arena arena;
  ParamStore& s = p.params();
  const auto all_zero = [&] {
    for (size_t k = 0; k < s.size(); ++k)
      if (s.grads()[k] != 0.0f) return false;
    return true;
  };
  episode_grad(p, e, arena, LossWeights{});
  p.zero_grad();  // first call: everything
  EXPECT_TRUE(all_zero());
  for (int round = 0; round < 2; ++round) {
    episode_grad(p, e, arena, LossWeights{}, {}, /*zero=*/false);
    EXPECT_FALSE(all_zero());
    p.zero_grad();  // embedding rows of the episode's ids only
    EXPECT_TRUE(all_zero());
  }
  // Gradients written while the LM was trainable, then frozen, then trainable again.
  episode_grad(p, e, arena, LossWeights{}, {}, false);
  s.set_frozen_prefix("lm.", true);
  p.zero_grad();
  s.set_frozen_prefix("lm.", false);
  p.zero_grad();
  EXPECT_TRUE(all_zero());
}

TEST(FlamingoPolicy, CheckpointRoundTrip) {
  FlamingoConfig c = tiny_config();
  c.vision.bn_mode = BnMode::kRunningStats;
  FlamingoPolicy p(c, 23);
  set_gates(p, 0.3f, 0.2f);
  for (int k = 0; k < 2; ++k) p.vision().running_mean(k).data[1] = 0.25f * (k + 1);
  const auto path = temp_path("policy.safetensors");
  p.save(path, {{"policy_version", "7"}});
  const SafetensorsFile f = SafetensorsFile::open(path);
  EXPECT_EQ(f.metadata().at("policy_version"), "7");
  EXPECT_EQ(FlamingoPolicy::config_from_checkpoint(f), c);
  auto q = FlamingoPolicy::from_checkpoint(path);
  ASSERT_EQ(q->params().size(), p.params().size());
  EXPECT_EQ(std::memcmp(q->params().data(), p.params().data(), p.params().size() * sizeof(float)),
            0);
  EXPECT_EQ(q->vision().running_mean(1).data[1], 0.5f);
  const TinyEpisode e = make_episode(4);
  Arena a1, a2;
  FlamingoEncodePass e1, e2;
  FlamingoEpisodePass x1, x2;
  const auto o1 = p.forward(x1, e.view(), p.encode_images(e1, e.images, iota_index(e.M), a1), a1);
  const auto o2 = q->forward(x2, e.view(), q->encode_images(e2, e.images, iota_index(e.M), a2), a2);
  for (int k = 0; k < 18; ++k) EXPECT_EQ(o1.logp.data[k], o2.logp.data[k]);
  // A policy of another size refuses the file.
  FlamingoConfig other = c;
  other.heads.num_actions = 7;
  FlamingoPolicy r(other, 1);
  EXPECT_THROW(r.load(f), std::runtime_error);
  std::filesystem::remove(path);
}

TEST(FlamingoConfigJson, RoundTripsAndValidates) {
  for (const char* name : {"small", "distilgpt2"}) {
    FlamingoConfig c = FlamingoConfig::preset(name);
    EXPECT_EQ(FlamingoConfig::from_json(c.to_json()), c) << name;
  }
  FlamingoConfig c = tiny_config();
  c.lm_mode = LmMode::kFrozenAll;
  c.vision.input = VisionInput::kRgb;
  c.vision.rgb_size = 147;
  c.vision.bn_mode = BnMode::kRunningStats;
  c.xattn.media_mode = MediaMode::kOnlyImmediate;
  EXPECT_EQ(FlamingoConfig::from_json(c.to_json()), c);
  // `small` is the PyTorch yardstick's small LM: 4 blocks, 128 wide, 4 heads.
  EXPECT_EQ(FlamingoConfig::small().d(), 128);
  EXPECT_EQ(FlamingoConfig::small().lm.n_layer, 4);
  EXPECT_EQ(FlamingoConfig::small().lm.n_head, 4);
  EXPECT_THROW(FlamingoConfig::from_json(R"({"lm_mode":"frozen"})"), std::invalid_argument);
  EXPECT_THROW(FlamingoConfig::from_json(R"({"vision":{"input":"rgb","rgb_size":50}})"),
               std::invalid_argument);
  EXPECT_THROW(FlamingoConfig::preset("large"), std::invalid_argument);
}

TEST(FlamingoPolicy, TooManyImagesAndBadInputsThrow) {
  FlamingoPolicy p(tiny_config(), 2);
  Arena arena;
  FlamingoEncodePass ep;
  std::vector<uint8_t> img(147, 1);
  const std::vector<int32_t> idx = {8};  // num_media_embeds = 8
  EXPECT_THROW(p.encode_images(ep, img, idx, arena), std::invalid_argument);
  const TinyEpisode e = make_episode(1);
  TensorView lat = p.encode_images(ep, e.images, iota_index(e.M), arena);
  FlamingoEpisodePass pass;
  std::vector<int32_t> bad_dec = {100};
  EXPECT_THROW(p.forward(pass, {e.ids, e.ml, bad_dec, {}}, lat, arena), std::invalid_argument);
  TensorView fewer = lat.row_range(0, 2 * 4).reshape({2, 4, 16});
  EXPECT_THROW(p.forward(pass, e.view(), fewer, arena), std::invalid_argument);
  EXPECT_THROW(p.make_state(64, 9), std::invalid_argument);
}

TEST(FlamingoPolicy, RgbVariantRunsEndToEnd) {
  FlamingoConfig c = tiny_config();
  c.vision.input = VisionInput::kRgb;
  c.vision.rgb_size = 56;
  FlamingoPolicy p(c, 3);
  set_gates(p, 0.5f, 0.5f);
  const TinyEpisode e = make_episode(2, c.image_bytes(), 256);
  Arena arena;
  episode_grad(p, e, arena, LossWeights{});
  const TensorView g = p.params().grad(p.params().at("vision.patch.weight"));
  double n = 0.0;
  for (int64_t k = 0; k < g.numel(); ++k) n += std::abs(g.data[k]);
  EXPECT_GT(n, 0.0);
}

}  // namespace
}  // namespace vlmhrl::model
