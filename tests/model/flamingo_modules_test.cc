// Flamingo modules: finite-difference gradient checks at tiny sizes, the media mask (the
// worked example of docs/design/flamingo.md §3.3), the tau = 0 rule, and the distilgpt2 parameter
// counts.
#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <string>
#include <vector>

#include "gradcheck.h"
#include "vlmhrl/model/arena.h"
#include "vlmhrl/model/flamingo/modules.h"
#include "vlmhrl/model/ops.h"

namespace vlmhrl::model {
namespace {

using flamingo::ActorCriticHeads;
using flamingo::FeedForward;
using flamingo::GatedCrossAttentionBlock;
using flamingo::MaskedCrossAttention;
using flamingo::PerceiverResampler;
using flamingo::VisionEncoder;
using testing::GradcheckOptions;
using testing::random_vector;

int64_t registered(const ParamStore& s) {
  int64_t n = 0;
  for (const auto& p : s.infos()) n += p.numel;
  return n;
}

// Checks every parameter of the store (all coordinates, or max_checks random ones each).
void check_params(ParamStore& s, const std::function<double()>& loss, const GradcheckOptions& opt) {
  for (size_t id = 0; id < s.count(); ++id) {
    const auto i = static_cast<ParamStore::Id>(id);
    EXPECT_GRADCHECK(testing::gradcheck(s.info(i).name, loss, s.value(i).data,
                                        static_cast<size_t>(s.info(i).numel),
                                        s.grad_storage(i).data, opt));
  }
}

TEST(FlamingoParamCounts, DistilGpt2SizesMatchTheSpec) {
  const FlamingoConfig c = FlamingoConfig::distilgpt2();
  {
    ParamStore s;
    VisionEncoder v;
    v.register_params(s, "vision", 768, c.vision);
    EXPECT_EQ(registered(s), 10'960'128);
  }
  {
    // docs/design/flamingo.md §3.7 counts at the authors' 16 media positions; our default holds 129
    // images (113 more 768-wide position embeddings).
    ParamStore s;
    PerceiverResampler r;
    FlamingoResamplerConfig authors = c.resampler;
    authors.num_media_embeds = 16;
    r.register_params(s, "resampler", 768, authors);
    EXPECT_EQ(registered(s), 12'655'104);
    ParamStore s129;
    PerceiverResampler r129;
    EXPECT_EQ(c.resampler.num_media_embeds, 129);
    r129.register_params(s129, "resampler", 768, c.resampler);
    EXPECT_EQ(registered(s129), 12'655'104 + 113 * 768);
  }
  {
    ParamStore s;
    GatedCrossAttentionBlock g;
    g.register_params(s, "xattn.0", 768, c.xattn);
    EXPECT_EQ(registered(s), 6'294'530);
  }
  {
    ParamStore s;
    ActorCriticHeads h;
    h.register_params(s, "", 768, c.heads);
    EXPECT_EQ(registered(s), 54'676 + 49'281);
  }
  EXPECT_EQ(c.num_xattn_blocks(), 2);
  EXPECT_EQ(FlamingoConfig::small().num_xattn_blocks(), 2);
}

TEST(FlamingoFeedForward, GradientsMatchFiniteDifferences) {
  ParamStore s;
  FeedForward ff;
  ff.register_params(s, "ff", 8, 4);
  s.finalize();
  Rng rng(3);
  ff.init(rng);
  init_normal(s.value(s.at("ff.norm.weight")), rng, 1.0f, 0.3f);
  init_normal(s.value(s.at("ff.norm.bias")), rng, 0.0f, 0.3f);
  auto x = random_vector(5 * 8, 11), w = random_vector(5 * 8, 12);
  std::vector<float> dx(x.size(), 0.0f);
  Arena arena;
  const auto loss = [&] {
    arena.reset();
    FeedForward::Pass p;
    TensorView out = ff.forward(p, testing::view(x, {5, 8}), arena);
    return testing::weighted_sum(out.data, w.data(), w.size());
  };
  FeedForward::Pass p;
  ff.forward(p, testing::view(x, {5, 8}), arena);
  ff.backward(p, testing::view(w, {5, 8}), testing::view(dx, {5, 8}), arena);
  EXPECT_GRADCHECK(testing::gradcheck("x", loss, x, dx));
  check_params(s, loss, {});
}

TEST(FlamingoResampler, GradientsMatchFiniteDifferences) {
  FlamingoResamplerConfig rc;
  rc.depth = 2;
  rc.heads = 2;
  rc.dim_head = 4;
  rc.num_latents = 3;
  rc.num_media_embeds = 4;
  rc.ff_mult = 2;
  ParamStore s;
  PerceiverResampler r;
  r.register_params(s, "resampler", 8, rc);
  s.finalize();
  Rng rng(5);
  r.init(rng);
  const int64_t N = 3, n = 5, d = 8;
  const std::vector<int32_t> index = {2, 0, 2};  // a repeated index accumulates its gradient
  auto x = random_vector(N * n * d, 21), w = random_vector(N * 3 * d, 22);
  std::vector<float> dx(x.size(), 0.0f);
  Arena arena;
  const auto loss = [&] {
    arena.reset();
    PerceiverResampler::Pass p;
    TensorView out = r.forward(p, testing::view(x, {N, n, d}), index, arena);
    return testing::weighted_sum(out.data, w.data(), w.size());
  };
  PerceiverResampler::Pass p;
  r.forward(p, testing::view(x, {N, n, d}), index, arena);
  r.backward(p, testing::view(w, {N, 3, d}), testing::view(dx, {N, n, d}), arena);
  EXPECT_GRADCHECK(testing::gradcheck("tokens", loss, x, dx));
  check_params(s, loss, {});
}

TEST(FlamingoResampler, ImagesAreIndependentAndTooManyImagesThrow) {
  FlamingoResamplerConfig rc;
  rc.depth = 1;
  rc.heads = 2;
  rc.dim_head = 4;
  rc.num_latents = 3;
  rc.num_media_embeds = 4;
  ParamStore s;
  PerceiverResampler r;
  r.register_params(s, "r", 8, rc);
  s.finalize();
  Rng rng(6);
  r.init(rng);
  auto x = random_vector(3 * 5 * 8, 31);
  Arena arena;
  PerceiverResampler::Pass p3, p1;
  const std::vector<int32_t> index = {0, 1, 2};
  TensorView all = r.forward(p3, testing::view(x, {3, 5, 8}), index, arena);
  std::vector<float> second(x.begin() + 40, x.begin() + 80);
  const std::vector<int32_t> one = {1};
  TensorView alone = r.forward(p1, testing::view(second, {1, 5, 8}), one, arena);
  for (int k = 0; k < 3 * 8; ++k) EXPECT_NEAR(alone.data[k], all.data[3 * 8 + k], 1e-6);
  const std::vector<int32_t> bad = {4};
  EXPECT_THROW(r.forward(p1, testing::view(second, {1, 5, 8}), bad, arena), std::invalid_argument);
}

TEST(FlamingoMediaMask, WorkedExampleAndTauZeroRule) {
  // docs/design/flamingo.md §3.3, docs/design/high-level-policy.md §6.3: media at tokens 13, 25,
  // 27, 28, 39 of 45.
  std::vector<uint8_t> ml(45, 0);
  for (int t : {13, 25, 27, 28, 39}) ml[t] = 1;
  const int64_t L = 4;
  std::vector<int32_t> b, e;
  flamingo::media_key_ranges_from(ml, 0, 5, L, MediaMode::kAllPrevious, b, e);
  for (int t = 0; t <= 12; ++t) EXPECT_EQ(e[t] - b[t], 0) << t;  // the goal sees nothing
  EXPECT_EQ(b[32], 0);
  EXPECT_EQ(e[32], 4 * L);  // media 1..4
  EXPECT_EQ(e[13], 1 * L);
  EXPECT_EQ(e[44], 5 * L);
  flamingo::media_key_ranges_from(ml, 0, 5, L, MediaMode::kOnlyImmediate, b, e);
  for (int t = 0; t <= 12; ++t) EXPECT_EQ(e[t] - b[t], 0) << t;
  EXPECT_EQ(b[32], 3 * L);  // only media 4
  EXPECT_EQ(e[32], 4 * L);
  EXPECT_EQ(b[26], 1 * L);
  EXPECT_EQ(e[26], 2 * L);
  // A continuation starting after token 20 (tau0 = 1) gives the same ranges.
  std::vector<int32_t> b2, e2;
  flamingo::media_key_ranges_from(std::span<const uint8_t>(ml).subspan(21), 1, 5, L,
                                  MediaMode::kOnlyImmediate, b2, e2);
  for (size_t t = 0; t < b2.size(); ++t) {
    EXPECT_EQ(b2[t], b[t + 21]);
    EXPECT_EQ(e2[t], e[t + 21]);
  }
  EXPECT_THROW(flamingo::media_key_ranges_from(ml, 0, 4, L, MediaMode::kAllPrevious, b, e),
               std::invalid_argument);
}

class FlamingoCrossAttention : public ::testing::TestWithParam<MediaMode> {};

TEST_P(FlamingoCrossAttention, GradientsMatchAndTauZeroRowsAreZero) {
  const int64_t d = 8, T = 7, M = 3, L = 2;
  ParamStore s;
  MaskedCrossAttention xa;
  xa.register_params(s, "x", d, 2, 4);
  s.finalize();
  Rng rng(7);
  xa.init(rng);
  const std::vector<uint8_t> ml = {0, 0, 1, 0, 1, 1, 0};  // tau 0 0 1 1 2 3 3
  std::vector<int32_t> kb, ke;
  flamingo::media_key_ranges_from(ml, 0, M, L, GetParam(), kb, ke);
  auto x = random_vector(T * d, 41), media = random_vector(M * L * d, 42);
  auto w = random_vector(T * d, 43);
  std::vector<float> dx(x.size(), 0.0f);
  std::vector<float> dm(media.size(), 0.0f);
  Arena arena;
  const auto loss = [&] {
    arena.reset();
    MaskedCrossAttention::Pass p;
    TensorView out =
        xa.forward(p, testing::view(x, {T, d}), testing::view(media, {M * L, d}), kb, ke, arena);
    return testing::weighted_sum(out.data, w.data(), w.size());
  };
  MaskedCrossAttention::Pass p;
  TensorView out =
      xa.forward(p, testing::view(x, {T, d}), testing::view(media, {M * L, d}), kb, ke, arena);
  for (int t = 0; t < 2; ++t)
    for (int c = 0; c < d; ++c) EXPECT_EQ(out.data[t * d + c], 0.0f);
  const std::vector<float> out1(out.data, out.data + T * d);
  xa.backward(p, testing::view(w, {T, d}), testing::view(dx, {T, d}),
              testing::view(media, {M * L, d}).data == nullptr ? TensorView{}
                                                               : testing::view(dm, {M * L, d}),
              arena);
  for (int k = 0; k < 2 * d; ++k) EXPECT_EQ(dx[k], 0.0f);  // tau = 0 rows pass no gradient
  EXPECT_GRADCHECK(testing::gradcheck("x", loss, x, dx));
  EXPECT_GRADCHECK(testing::gradcheck("media", loss, media, dm));
  check_params(s, loss, {});
  if (GetParam() == MediaMode::kOnlyImmediate) {
    // Media 1 is seen only by tokens with tau = 1 (2, 3); perturbing media 3 leaves them.
    arena.reset();
    MaskedCrossAttention::Pass p2;
    for (int k = 2 * L * d; k < 3 * L * d; ++k) media[k] += 0.5f;
    TensorView o2 =
        xa.forward(p2, testing::view(x, {T, d}), testing::view(media, {M * L, d}), kb, ke, arena);
    for (int k = 0; k < 5 * d; ++k) EXPECT_EQ(o2.data[k], out1[k]) << k;
  }
}

INSTANTIATE_TEST_SUITE_P(Modes, FlamingoCrossAttention,
                         ::testing::Values(MediaMode::kAllPrevious, MediaMode::kOnlyImmediate));

TEST(FlamingoGatedBlock, IdentityAtInitAndGradientsMatch) {
  const int64_t d = 8, T = 6, M = 2, L = 3;
  FlamingoCrossAttnConfig xc;
  xc.heads = 2;
  xc.dim_head = 4;
  xc.ff_mult = 2;
  ParamStore s;
  GatedCrossAttentionBlock g;
  g.register_params(s, "g", d, xc);
  s.finalize();
  Rng rng(8);
  g.init(rng);
  const std::vector<uint8_t> ml = {0, 1, 0, 0, 1, 0};
  std::vector<int32_t> kb, ke;
  flamingo::media_key_ranges_from(ml, 0, M, L, MediaMode::kAllPrevious, kb, ke);
  auto x = random_vector(T * d, 51), media = random_vector(M * L * d, 52);
  auto w = random_vector(T * d, 53);
  std::vector<float> dx(x.size(), 0.0f);
  std::vector<float> dm(media.size(), 0.0f);
  Arena arena;
  {
    GatedCrossAttentionBlock::Pass p;
    TensorView z =
        g.forward(p, testing::view(x, {T, d}), testing::view(media, {M * L, d}), kb, ke, arena);
    for (int k = 0; k < T * d; ++k) EXPECT_EQ(z.data[k], x[k]);
  }
  s.value(g.attn_gate()).data[0] = 0.7f;
  s.value(g.ff_gate()).data[0] = -0.4f;
  const auto loss = [&] {
    arena.reset();
    GatedCrossAttentionBlock::Pass p;
    TensorView z =
        g.forward(p, testing::view(x, {T, d}), testing::view(media, {M * L, d}), kb, ke, arena);
    return testing::weighted_sum(z.data, w.data(), w.size());
  };
  arena.reset();
  GatedCrossAttentionBlock::Pass p;
  g.forward(p, testing::view(x, {T, d}), testing::view(media, {M * L, d}), kb, ke, arena);
  TensorView dxv = g.backward(p, testing::view(w, {T, d}), testing::view(dm, {M * L, d}), arena);
  std::copy(dxv.data, dxv.data + T * d, dx.begin());
  EXPECT_GRADCHECK(testing::gradcheck("x", loss, x, dx));
  EXPECT_GRADCHECK(testing::gradcheck("media", loss, media, dm));
  check_params(s, loss, {});
}

struct VisionCase {
  VisionInput input;
  bool batch_stats;
  int width, d;
};

class FlamingoVision : public ::testing::TestWithParam<VisionCase> {};

TEST_P(FlamingoVision, GradientsMatchFiniteDifferences) {
  const VisionCase vc = GetParam();
  FlamingoVisionConfig cfg;
  cfg.input = vc.input;
  cfg.width = vc.width;
  cfg.bow_max_value = 12;
  cfg.rgb_size = 14;
  cfg.bn_momentum = 1.0f;
  ParamStore s;
  VisionEncoder v;
  v.register_params(s, "vision", vc.d, cfg);
  s.finalize();
  Rng rng(9);
  v.init(rng);
  // Finite differences across a ReLU kink are meaningless; BatchNorm shifts of 2..3 standard
  // deviations keep almost every unit away from 0 so that a step of 3e-3 rarely crosses one.
  for (const char* n : {"vision.bn1.weight", "vision.bn2.weight"})
    init_uniform(s.value(s.at(n)), rng, 0.5f, 1.0f);
  for (const char* n : {"vision.bn1.bias", "vision.bn2.bias"})
    init_uniform(s.value(s.at(n)), rng, 2.0f, 3.0f);
  const int64_t N = 3;
  std::vector<uint8_t> images(static_cast<size_t>(N * v.image_bytes()));
  for (auto& b : images)
    b = static_cast<uint8_t>(rng.below(vc.input == VisionInput::kRgb ? 256 : 12));
  auto w = random_vector(N * 49 * vc.d, 61);
  Arena arena;
  if (!vc.batch_stats) {
    // Running statistics near this batch's (momentum 1 copies them), so the pre-activations
    // are normalised as in a trained model, then moved a little so they differ.
    VisionEncoder::Pass warm;
    v.forward(warm, images, N, true, true, arena);
    for (int k = 0; k < 2; ++k)
      for (int c = 0; c < vc.width; ++c) {
        v.running_mean(k).data[c] += rng.uniform(-0.1f, 0.1f);
        v.running_var(k).data[c] *= rng.uniform(0.8f, 1.2f);
      }
  }
  const auto loss = [&] {
    arena.reset();
    VisionEncoder::Pass p;
    TensorView out = v.forward(p, images, N, vc.batch_stats, false, arena);
    return testing::weighted_sum(out.data, w.data(), w.size());
  };
  VisionEncoder::Pass p;
  TensorView out = v.forward(p, images, N, vc.batch_stats, false, arena);
  EXPECT_EQ(out.dim(0), N);
  EXPECT_EQ(out.dim(1), 49);
  EXPECT_EQ(out.dim(2), vc.d);
  v.backward(p, testing::view(w, {N, 49, vc.d}), arena);
  GradcheckOptions opt;
  opt.step = 3e-3;
  opt.atol = 5e-3;
  opt.rtol = 5e-2;
  opt.max_checks = 40;
  check_params(s, loss, opt);
}

INSTANTIATE_TEST_SUITE_P(Inputs, FlamingoVision,
                         ::testing::Values(VisionCase{VisionInput::kSymbolic, true, 4, 6},
                                           VisionCase{VisionInput::kSymbolic, false, 4, 4},
                                           VisionCase{VisionInput::kRgb, true, 4, 4},
                                           VisionCase{VisionInput::kRgb, false, 3, 5}));

TEST(MediaKeyRanges, WorkedExampleOfTheSpec) {
  // docs/design/flamingo.md §3.3: media at tokens 13, 25, 27, 28, 39 of a 45-token history.
  const int64_t T = 45, per = 64;
  std::vector<uint8_t> ml(T, 0);
  for (int t : {13, 25, 27, 28, 39}) ml[t] = 1;
  std::vector<int32_t> kb, ke;
  flamingo::media_key_ranges_from(ml, 0, 5, per, MediaMode::kAllPrevious, kb, ke);
  EXPECT_EQ(ke[12], 0);  // goal text sees nothing
  EXPECT_EQ(kb[32], 0);  // all-previous: media 1..4
  EXPECT_EQ(ke[32], 4 * per);
  flamingo::media_key_ranges_from(ml, 0, 5, per, MediaMode::kOnlyImmediate, kb, ke);
  EXPECT_EQ(kb[32], 3 * per);  // immediate: media 4 only
  EXPECT_EQ(ke[32], 4 * per);
  EXPECT_EQ(kb[44], 4 * per);
  EXPECT_EQ(ke[44], 5 * per);
  // An incremental call resumes from the images already seen (tau0).
  std::vector<uint8_t> tail(ml.begin() + 30, ml.end());
  std::vector<int32_t> kb2, ke2;
  flamingo::media_key_ranges_from(tail, 4, 5, per, MediaMode::kOnlyImmediate, kb2, ke2);
  for (size_t t = 0; t < tail.size(); ++t) {
    EXPECT_EQ(kb2[t], kb[30 + t]);
    EXPECT_EQ(ke2[t], ke[30 + t]);
  }
  EXPECT_THROW(flamingo::media_key_ranges_from(ml, 0, 4, per, MediaMode::kOnlyImmediate, kb, ke),
               std::invalid_argument);
}

TEST(FlamingoVision, BowTokenLayoutAndRunningStatsUpdate) {
  FlamingoVisionConfig cfg;
  cfg.width = 2;
  cfg.bow_max_value = 12;
  ParamStore s;
  VisionEncoder v;
  v.register_params(s, "vision", 2, cfg);
  s.finalize();
  Rng rng(10);
  v.init(rng);
  // Image whose only non-zero cell is (i=2, j=5): token 2*7+5 = 19 differs from the others.
  std::vector<uint8_t> img(147, 0);
  img[(2 * 7 + 5) * 3 + 0] = 7;
  Arena arena;
  VisionEncoder::Pass p;
  TensorView stem_only = v.forward(p, img, 1, false, false, arena);
  (void)stem_only;
  const float* stem = p.stem.data;  // [1, 7, 7, W]
  const float* E = s.value(s.at("vision.bow.weight")).data;
  for (int c = 0; c < 2; ++c) {
    EXPECT_FLOAT_EQ(stem[19 * 2 + c], E[7 * 2 + c] + E[(12 + 0) * 2 + c] + E[(24 + 0) * 2 + c]);
    EXPECT_FLOAT_EQ(stem[18 * 2 + c], E[0 * 2 + c] + E[12 * 2 + c] + E[24 * 2 + c]);
  }
  const float rm0 = v.running_mean(0).data[0];
  v.forward(p, img, 1, true, false, arena);
  EXPECT_EQ(v.running_mean(0).data[0], rm0);
  v.forward(p, img, 1, true, true, arena);
  EXPECT_NE(v.running_mean(0).data[0], rm0);
  std::vector<uint8_t> bad(147, 12);
  EXPECT_THROW(v.forward(p, bad, 1, true, false, arena), std::invalid_argument);
}

TEST(FlamingoHeads, GradientsThroughMaskedCategoricalMatch) {
  FlamingoHeadsConfig hc;
  hc.num_actions = 5;
  hc.hidden = 6;
  ParamStore s;
  ActorCriticHeads h;
  h.register_params(s, "", 8, hc);
  s.finalize();
  Rng rng(11);
  h.init(rng);
  // Row-normalised init, zero biases.
  TensorView w1 = s.value(s.at("actor.0.weight"));
  double norm = 0.0;
  for (int c = 0; c < 8; ++c) norm += w1.data[c] * w1.data[c];
  EXPECT_NEAR(norm, 1.0, 1e-5);
  EXPECT_EQ(s.value(s.at("critic.2.bias")).data[0], 0.0f);
  init_uniform(s.value(s.at("actor.2.bias")), rng, -0.5f, 0.5f);
  const int64_t K = 3;
  const std::vector<uint8_t> mask = {1, 0, 1, 1, 1};
  const std::vector<int32_t> actions = {2, 0, 4};
  auto x = random_vector(K * 8, 71);
  std::vector<float> dx(x.size(), 0.0f);
  const std::vector<float> cl = {0.7f, -1.2f, 0.4f}, ch = {0.3f, 0.5f, -0.8f},
                           cv = {1.1f, -0.6f, 0.9f};
  Arena arena;
  const auto loss = [&] {
    arena.reset();
    ActorCriticHeads::Pass p;
    h.forward(p, testing::view(x, {K, 8}), arena);
    flamingo::apply_action_mask(p.logits, mask);
    TensorView logp = arena.alloc({K, 5}), ent = arena.alloc({K});
    categorical_forward(logp, {}, ent, p.logits, {});
    double l = 0.0;
    for (int k = 0; k < K; ++k)
      l += cl[k] * logp.data[k * 5 + actions[k]] + ch[k] * ent.data[k] + cv[k] * p.value.data[k];
    return l;
  };
  ActorCriticHeads::Pass p;
  h.forward(p, testing::view(x, {K, 8}), arena);
  flamingo::apply_action_mask(p.logits, mask);
  TensorView logp = arena.alloc({K, 5}), ent = arena.alloc({K});
  categorical_forward(logp, {}, ent, p.logits, {});
  for (int k = 0; k < K; ++k) EXPECT_EQ(std::exp(logp.data[k * 5 + 1]), 0.0f);
  TensorView dlogits = arena.alloc_zero({K, 5});
  std::vector<float> dlp(cl), dh(ch);
  categorical_backward(dlogits, testing::view(dlp, {K}), testing::view(dh, {K}), logp, actions);
  for (int k = 0; k < K; ++k) dlogits.data[k * 5 + 1] = 0.0f;  // masked logits are constants
  std::vector<float> dv(cv);
  h.backward(p, dlogits, testing::view(dv, {K}), testing::view(dx, {K, 8}), arena);
  EXPECT_GRADCHECK(testing::gradcheck("x", loss, x, dx));
  check_params(s, loss, {});
}

}  // namespace
}  // namespace vlmhrl::model
