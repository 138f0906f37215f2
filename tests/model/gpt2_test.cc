#include "vlmhrl/model/gpt2.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "gpt2_reference.h"
#include "gradcheck.h"

namespace vlmhrl::model {
namespace {

using testing::ReferenceGpt2;

// 2 blocks, 16 wide, 2 heads of 8, MLP 24 wide (not 4x, to exercise n_inner), vocab 50.
Gpt2Config tiny_config() {
  Gpt2Config c;
  c.n_layer = 2;
  c.n_embd = 16;
  c.n_head = 2;
  c.vocab_size = 50;
  c.n_positions = 32;
  c.n_inner = 24;
  return c;
}

// Weights of order 0.3 (much larger than the HF init) so every path carries signal;
// LayerNorm gains around 1.
void randomize(Gpt2& m, uint64_t seed) {
  ParamStore& s = m.params();
  Rng rng(seed);
  for (size_t id = 0; id < s.count(); ++id) {
    TensorView v = s.value(static_cast<int>(id));
    const bool ln_gain = s.info(static_cast<int>(id)).name.find("ln_") != std::string::npos &&
                         s.info(static_cast<int>(id)).name.ends_with(".weight");
    for (int64_t i = 0; i < v.numel(); ++i)
      v.data[i] = (ln_gain ? 1.0f : 0.0f) + rng.uniform(-0.3f, 0.3f);
  }
}

ReferenceGpt2 reference_of(Gpt2& m) {
  ReferenceGpt2 r;
  r.n_layer = m.config().n_layer;
  r.n_embd = m.config().n_embd;
  r.n_head = m.config().n_head;
  r.n_inner = m.config().inner();
  for (const auto& name : m.param_names()) {
    const TensorView v = m.params().value(m.params().at(m.prefix() + name));
    r.w[name].assign(v.data, v.data + v.numel());
  }
  return r;
}

std::vector<int32_t> some_ids(int T, int V, uint64_t seed) {
  Rng rng(seed);
  std::vector<int32_t> ids(T);
  for (auto& id : ids) id = static_cast<int32_t>(rng.below(V));
  return ids;
}

TEST(Gpt2Config, PresetsAndParameterCounts) {
  const auto d = Gpt2Config::distilgpt2();
  EXPECT_EQ(d.n_layer, 6);
  EXPECT_EQ(d.n_embd, 768);
  EXPECT_EQ(d.n_head, 12);
  EXPECT_EQ(d.head_dim(), 64);
  EXPECT_EQ(d.vocab_size, 50257);
  EXPECT_EQ(d.n_positions, 1024);
  EXPECT_EQ(d.inner(), 3072);
  EXPECT_EQ(d.num_parameters(), 81'912'576);  // docs/design/gpt2.md §4.3
  Gpt2Config one = d;
  one.n_layer = 1;
  Gpt2Config zero = d;
  zero.n_layer = 2;
  EXPECT_EQ(zero.num_parameters() - one.num_parameters(), 7'087'872);  // per block
  const auto s = Gpt2Config::small();
  EXPECT_EQ(s.n_layer, 4);
  EXPECT_EQ(s.n_embd, 256);
  EXPECT_EQ(s.n_head, 4);
  EXPECT_EQ(s.head_dim(), 64);
  EXPECT_EQ(s.vocab_size, 50257);
  EXPECT_EQ(s.n_positions, 1024);
  EXPECT_EQ(Gpt2Config::preset("small"), s);
  EXPECT_EQ(Gpt2Config::preset("distilgpt2"), d);
  EXPECT_THROW(Gpt2Config::preset("gpt2-xl"), std::invalid_argument);
}

TEST(Gpt2Config, JsonRoundTripAndHuggingFaceConfig) {
  Gpt2Config c = tiny_config();
  c.resid_pdrop = 0.25f;
  EXPECT_EQ(Gpt2Config::from_json(c.to_json()), c);
  EXPECT_EQ(Gpt2Config::from_json(Gpt2Config::small().to_json()), Gpt2Config::small());
  // The distilgpt2 config.json as published (abridged to the keys that matter).
  const auto hf = Gpt2Config::from_json(R"({
    "_num_labels": 1, "activation_function": "gelu_new", "architectures": ["GPT2LMHeadModel"],
    "attn_pdrop": 0.1, "bos_token_id": 50256, "embd_pdrop": 0.1, "eos_token_id": 50256,
    "initializer_range": 0.02, "layer_norm_epsilon": 1e-05, "model_type": "gpt2",
    "n_ctx": 1024, "n_embd": 768, "n_head": 12, "n_inner": null, "n_layer": 6,
    "n_positions": 1024, "resid_pdrop": 0.1, "vocab_size": 50257})");
  EXPECT_EQ(hf.n_layer, 6);
  EXPECT_EQ(hf.n_head, 12);
  EXPECT_EQ(hf.n_inner, 0);
  EXPECT_FLOAT_EQ(hf.attn_pdrop, 0.1f);
  EXPECT_FLOAT_EQ(hf.layer_norm_epsilon, 1e-5f);
  EXPECT_NO_THROW(hf.validate());
  EXPECT_THROW(Gpt2Config::from_json(R"({"activation_function": "relu"})"), std::invalid_argument);
  EXPECT_THROW(Gpt2Config::from_json(R"({"n_head": "twelve"})"), std::invalid_argument);
  EXPECT_THROW(Gpt2Config::from_json("{"), std::invalid_argument);
  Gpt2Config bad = tiny_config();
  bad.n_head = 3;
  EXPECT_THROW(bad.validate(), std::invalid_argument);
  bad = tiny_config();
  bad.n_layer = 0;
  EXPECT_THROW(Gpt2 m(bad), std::invalid_argument);
}

TEST(Gpt2, DistilGpt2ShapesAndNames) {
  // Registered in a store that is never finalized: shapes and counts without allocating the
  // 82M parameters.
  ParamStore s;
  Gpt2 m(Gpt2Config::distilgpt2(), s, "");
  EXPECT_EQ(s.num_parameters(), 81'912'576);
  const auto names = m.param_names();
  EXPECT_EQ(names.size(), 2u + 6 * 12 + 2);
  EXPECT_EQ(s.count(), names.size());
  const auto shape = [&](const std::string& n) {
    const ParamInfo& pi = s.info(s.at(n));
    return std::vector<int64_t>(pi.shape.begin(), pi.shape.begin() + pi.ndim);
  };
  EXPECT_EQ(shape("wte.weight"), (std::vector<int64_t>{50257, 768}));
  EXPECT_EQ(shape("wpe.weight"), (std::vector<int64_t>{1024, 768}));
  EXPECT_EQ(shape("h.5.attn.c_attn.weight"), (std::vector<int64_t>{768, 2304}));
  EXPECT_EQ(shape("h.5.attn.c_proj.weight"), (std::vector<int64_t>{768, 768}));
  EXPECT_EQ(shape("h.0.mlp.c_fc.weight"), (std::vector<int64_t>{768, 3072}));
  EXPECT_EQ(shape("h.0.mlp.c_proj.weight"), (std::vector<int64_t>{3072, 768}));
  EXPECT_EQ(shape("h.3.ln_2.bias"), (std::vector<int64_t>{768}));
  EXPECT_EQ(shape("ln_f.weight"), (std::vector<int64_t>{768}));
}

TEST(Gpt2, ExternalStoreWithPrefix) {
  ParamStore store;
  const auto other = store.add("head.weight", {3});
  Gpt2 m(tiny_config(), store, "lm.");
  store.finalize();
  EXPECT_TRUE(store.find("lm.wte.weight").has_value());
  EXPECT_TRUE(store.find("lm.h.1.mlp.c_proj.bias").has_value());
  EXPECT_EQ(store.num_parameters(), tiny_config().num_parameters() + 3);
  (void)other;
  Rng rng(1);
  m.init_random(rng);
  Arena arena;
  Gpt2Pass pass;
  const auto ids = some_ids(5, 50, 2);
  const TensorView h = m.forward(pass, ids, arena);
  EXPECT_EQ(h.dim(0), 5);
  EXPECT_EQ(h.dim(1), 16);
}

TEST(Gpt2, HuggingFaceRandomInit) {
  Gpt2Config c = Gpt2Config::small();
  c.vocab_size = 4000;  // enough samples, less memory
  Gpt2 m(c);
  Rng rng(7);
  m.init_random(rng);
  const auto stats = [&](const std::string& name) {
    const TensorView v = m.params().value(m.params().at(name));
    double s = 0, s2 = 0;
    for (int64_t i = 0; i < v.numel(); ++i) s += v.data[i], s2 += double(v.data[i]) * v.data[i];
    const double mean = s / v.numel();
    return std::pair<double, double>(mean, std::sqrt(s2 / v.numel() - mean * mean));
  };
  EXPECT_NEAR(stats("wte.weight").second, 0.02, 0.0005);
  EXPECT_NEAR(stats("wpe.weight").second, 0.02, 0.001);
  EXPECT_NEAR(stats("h.0.attn.c_attn.weight").second, 0.02, 0.0005);
  EXPECT_NEAR(stats("h.2.mlp.c_fc.weight").second, 0.02, 0.0005);
  const double proj = 0.02 / std::sqrt(2.0 * 4);
  EXPECT_NEAR(stats("h.1.attn.c_proj.weight").second, proj, proj * 0.03);
  EXPECT_NEAR(stats("h.3.mlp.c_proj.weight").second, proj, proj * 0.03);
  EXPECT_EQ(stats("h.0.attn.c_attn.bias"), (std::pair<double, double>(0.0, 0.0)));
  EXPECT_EQ(stats("h.0.ln_1.weight"), (std::pair<double, double>(1.0, 0.0)));
  EXPECT_EQ(stats("ln_f.bias"), (std::pair<double, double>(0.0, 0.0)));
}

TEST(Gpt2, ForwardMatchesDoublePrecisionReference) {
  Gpt2 m(tiny_config());
  randomize(m, 11);
  const auto ref = reference_of(m);
  const auto ids = some_ids(13, 50, 3);
  Arena arena;
  Gpt2Pass pass;
  const TensorView h = m.forward(pass, ids, arena);
  const auto expect = ref.forward(std::vector<int>(ids.begin(), ids.end()));
  ASSERT_EQ(h.numel(), static_cast<int64_t>(expect.size()));
  double max_err = 0;
  for (size_t i = 0; i < expect.size(); ++i)
    max_err = std::max(max_err, std::abs(h.data[i] - expect[i]));
  EXPECT_LT(max_err, 2e-5);
  // Tied-embedding logits.
  std::vector<float> logits(13 * 50);
  m.logits(testing::view(logits, {13, 50}), h);
  const auto expect_logits = ref.logits(expect, 13, 50);
  max_err = 0;
  for (size_t i = 0; i < logits.size(); ++i)
    max_err = std::max(max_err, std::abs(logits[i] - expect_logits[i]));
  EXPECT_LT(max_err, 1e-4);
}

TEST(Gpt2, ForwardIsCausal) {
  Gpt2 m(tiny_config());
  randomize(m, 5);
  auto ids = some_ids(10, 50, 9);
  Arena arena;
  Gpt2Pass pass;
  const TensorView h = m.forward(pass, ids, arena);
  std::vector<float> before(h.data, h.data + h.numel());
  ids[7] = (ids[7] + 1) % 50;
  const TensorView h2 = m.forward(pass, ids, arena);
  for (int t = 0; t < 10; ++t) {
    double diff = 0;
    for (int c = 0; c < 16; ++c)
      diff = std::max(diff, double(std::abs(h2.data[t * 16 + c] - before[t * 16 + c])));
    if (t < 7)
      EXPECT_EQ(diff, 0.0) << "position " << t;
    else
      EXPECT_GT(diff, 1e-4) << "position " << t;
  }
}

// Whole-model gradient check: loss = sum(hidden * w) with fixed random w.
void check_gradients(const Gpt2Config& config, bool train, size_t checks_per_param) {
  Gpt2 m(config);
  randomize(m, 21);
  const int T = 7;
  const auto ids = some_ids(T, config.vocab_size, 4);
  auto w = testing::random_vector(static_cast<size_t>(T) * config.n_embd, 99);
  Arena arena;
  Gpt2Pass pass;
  pass.train = train;
  pass.dropout_seed = 1234;
  const auto loss = [&]() {
    arena.reset();
    const TensorView h = m.forward(pass, ids, arena);
    return testing::weighted_sum(h.data, w.data(), w.size());
  };
  arena.reset();
  m.params().zero_grad();
  const TensorView h = m.forward(pass, ids, arena);
  m.backward(pass, testing::view(w, {T, config.n_embd}), arena);
  (void)h;
  ParamStore& s = m.params();
  for (size_t id = 0; id < s.count(); ++id) {
    const ParamInfo& pi = s.info(static_cast<int>(id));
    TensorView g = s.grad(static_cast<int>(id));
    std::vector<float> analytic(g.data, g.data + g.numel());
    testing::GradcheckOptions opt;
    opt.max_checks = checks_per_param;
    opt.seed = 100 + id;
    EXPECT_GRADCHECK(testing::gradcheck(pi.name, loss, s.value(static_cast<int>(id)).data,
                                        static_cast<size_t>(pi.numel), analytic.data(), opt));
  }
}

TEST(Gpt2, GradientsMatchFiniteDifferences) {
  check_gradients(tiny_config(), false, 24);
}

TEST(Gpt2, GradientsWithDropoutMatchFiniteDifferences) {
  Gpt2Config c = tiny_config();
  c.embd_pdrop = 0.2f;
  c.resid_pdrop = 0.3f;
  check_gradients(c, true, 12);
}

TEST(Gpt2, DropoutOnlyInTrainPasses) {
  Gpt2Config c = tiny_config();
  c.resid_pdrop = 0.5f;
  c.embd_pdrop = 0.5f;
  Gpt2 m(c);
  randomize(m, 3);
  const auto ids = some_ids(6, 50, 1);
  Arena arena;
  Gpt2Pass eval, train;
  train.train = true;
  train.dropout_seed = 5;
  const TensorView a = m.forward(eval, ids, arena);
  const TensorView b = m.forward(train, ids, arena);
  const TensorView b2 = m.forward(train, ids, arena);
  Gpt2 plain(tiny_config());
  for (size_t i = 0; i < m.params().size(); ++i) plain.params().data()[i] = m.params().data()[i];
  Gpt2Pass p;
  const TensorView ref = plain.forward(p, ids, arena);
  EXPECT_TRUE(std::equal(a.data, a.data + a.numel(), ref.data));
  EXPECT_FALSE(std::equal(a.data, a.data + a.numel(), b.data));
  EXPECT_TRUE(std::equal(b.data, b.data + b.numel(), b2.data));  // same seed, same mask
  c.attn_pdrop = 0.1f;
  Gpt2 with_attn_dropout(c);
  EXPECT_NO_THROW(with_attn_dropout.forward(eval, ids, arena));
  EXPECT_THROW(with_attn_dropout.forward(train, ids, arena), std::invalid_argument);
}

// Per-block entry points with a hook between blocks (as Flamingo's cross-attention will be):
// h -> block0 -> hook(h) = h * 1.5 -> block1 -> ln_f; gradients through the hook by hand.
TEST(Gpt2, PerBlockEntryPointsWithHook) {
  Gpt2 m(tiny_config());
  randomize(m, 8);
  const int T = 6, C = 16;
  const auto ids = some_ids(T, 50, 6);
  auto w = testing::random_vector(T * C, 17);
  Arena arena;
  Gpt2Pass pass;
  const auto run = [&]() {
    TensorView h = m.embed(pass, ids, arena);
    h = m.block(0, pass, h, arena);
    TensorView hooked = arena.alloc({T, C});
    for (int i = 0; i < T * C; ++i) hooked.data[i] = 1.5f * h.data[i];
    h = m.block(1, pass, hooked, arena);
    return m.final_ln(pass, h, arena);
  };
  const auto loss = [&]() {
    arena.reset();
    const TensorView h = run();
    return testing::weighted_sum(h.data, w.data(), w.size());
  };
  // Without the hook the per-block path equals forward().
  {
    arena.reset();
    TensorView h = m.embed(pass, ids, arena);
    for (int i = 0; i < 2; ++i) h = m.block(i, pass, h, arena);
    const TensorView a = m.final_ln(pass, h, arena);
    Gpt2Pass p2;
    const TensorView b = m.forward(p2, ids, arena);
    EXPECT_TRUE(std::equal(a.data, a.data + a.numel(), b.data));
  }
  arena.reset();
  m.params().zero_grad();
  run();
  TensorView d = m.final_ln_backward(pass, testing::view(w, {T, C}), arena);
  d = m.block_backward(1, pass, d, arena);
  for (int i = 0; i < T * C; ++i) d.data[i] *= 1.5f;
  d = m.block_backward(0, pass, d, arena);
  m.embed_backward(pass, d, arena);
  for (const char* name : {"wte.weight", "wpe.weight", "h.0.attn.c_attn.weight",
                           "h.0.mlp.c_fc.bias", "h.1.ln_1.weight"}) {
    const auto id = m.params().at(name);
    const TensorView g = m.params().grad(id);
    std::vector<float> analytic(g.data, g.data + g.numel());
    testing::GradcheckOptions opt;
    opt.max_checks = 16;
    EXPECT_GRADCHECK(testing::gradcheck(name, loss, m.params().value(id).data,
                                        static_cast<size_t>(g.numel()), analytic.data(), opt));
  }
}

TEST(Gpt2, FrozenParametersGetNoGradient) {
  Gpt2 m(tiny_config());
  randomize(m, 2);
  m.params().set_frozen_prefix("h.0.", true);
  m.params().set_frozen(m.params().at("wte.weight"), true);
  const auto ids = some_ids(5, 50, 3);
  auto w = testing::random_vector(5 * 16, 4);
  Arena arena;
  Gpt2Pass pass;
  m.params().zero_grad();
  m.forward(pass, ids, arena);
  m.backward(pass, testing::view(w, {5, 16}), arena);
  const auto norm = [&](const char* name) {
    const TensorView g = m.params().grad_storage(m.params().at(name));
    double s = 0;
    for (int64_t i = 0; i < g.numel(); ++i) s += std::abs(g.data[i]);
    return s;
  };
  EXPECT_EQ(norm("h.0.attn.c_attn.weight"), 0.0);
  EXPECT_EQ(norm("wte.weight"), 0.0);
  EXPECT_GT(norm("wpe.weight"), 0.0);  // below the frozen block: the input gradient flows
  EXPECT_GT(norm("h.1.mlp.c_fc.weight"), 0.0);
}

TEST(Gpt2, KvCacheMatchesFullRecompute) {
  Gpt2Config c;
  c.n_layer = 3;
  c.n_embd = 64;
  c.n_head = 4;
  c.vocab_size = 300;
  c.n_positions = 64;
  Gpt2 m(c);
  Rng rng(31);
  m.init_random(rng);
  // Larger weights than the HF init, so attention is far from uniform.
  randomize(m, 31);
  const int T = 40;
  const auto ids = some_ids(T, c.vocab_size, 12);
  Arena full_arena, arena;
  Gpt2Pass pass;
  const TensorView full = m.forward(pass, ids, full_arena);
  for (const std::vector<int>& chunks : {std::vector<int>{T}, std::vector<int>{1, 3, 5, 31},
                                         std::vector<int>(T, 1), std::vector<int>{16, 16, 8}}) {
    Gpt2KvCache cache = m.make_kv_cache(48);
    int begin = 0;
    double max_err = 0;
    for (int n : chunks) {
      arena.reset();
      const TensorView h =
          m.forward_cached(cache, std::span<const int32_t>(ids).subspan(begin, n), arena);
      ASSERT_EQ(h.dim(0), n);
      for (int64_t i = 0; i < h.numel(); ++i)
        max_err = std::max(max_err, double(std::abs(h.data[i] - full.data[begin * 64 + i])));
      begin += n;
    }
    EXPECT_EQ(cache.length, T);
    EXPECT_LT(max_err, 1e-5) << "chunks " << chunks.size();
  }
  // Overflow and reset.
  Gpt2KvCache cache = m.make_kv_cache(8);
  arena.reset();
  m.forward_cached(cache, std::span<const int32_t>(ids).first(6), arena);
  EXPECT_THROW(m.forward_cached(cache, std::span<const int32_t>(ids).first(3), arena),
               std::invalid_argument);
  cache.reset();
  EXPECT_NO_THROW(m.forward_cached(cache, std::span<const int32_t>(ids).first(8), arena));
  EXPECT_THROW(m.make_kv_cache(65), std::invalid_argument);
}

// The cached per-block path with a hook between blocks equals the full per-block path with
// the same hook (the hook here is position-wise, as a cross-attention to fixed media is).
TEST(Gpt2, KvCachePerBlockWithHookMatchesFullPass) {
  Gpt2 m(tiny_config());
  randomize(m, 14);
  const int T = 12, C = 16;
  const auto ids = some_ids(T, 50, 21);
  const auto hook = [&](TensorView h, Arena& arena) {
    TensorView out = arena.alloc({h.dim(0), C});
    for (int64_t i = 0; i < h.numel(); ++i) out.data[i] = h.data[i] + 0.25f * std::sin(h.data[i]);
    return out;
  };
  Arena full_arena, arena;
  Gpt2Pass pass;
  TensorView h = m.embed(pass, ids, full_arena);
  for (int i = 0; i < 2; ++i) h = hook(m.block(i, pass, h, full_arena), full_arena);
  const TensorView full = m.final_ln(pass, h, full_arena);
  Gpt2KvCache cache = m.make_kv_cache(T);
  double max_err = 0;
  for (int begin = 0; begin < T; begin += 4) {
    arena.reset();
    const auto chunk = std::span<const int32_t>(ids).subspan(begin, 4);
    TensorView x = m.embed_cached(cache, chunk, arena);
    for (int i = 0; i < 2; ++i) x = hook(m.block_cached(i, cache, x, arena), arena);
    Gpt2::commit(cache, 4);
    const TensorView out = m.final_ln_inference(x, arena);
    for (int64_t k = 0; k < out.numel(); ++k)
      max_err = std::max(max_err, double(std::abs(out.data[k] - full.data[begin * C + k])));
  }
  EXPECT_LT(max_err, 1e-5);
}

TEST(Gpt2, RejectsBadInputs) {
  Gpt2 m(tiny_config());
  Arena arena;
  Gpt2Pass pass;
  const std::vector<int32_t> too_long(33, 1), bad_id = {1, 50}, negative = {-1}, empty;
  EXPECT_THROW(m.forward(pass, too_long, arena), std::invalid_argument);
  EXPECT_THROW(m.forward(pass, bad_id, arena), std::invalid_argument);
  EXPECT_THROW(m.forward(pass, negative, arena), std::invalid_argument);
  EXPECT_THROW(m.forward(pass, empty, arena), std::invalid_argument);
  const std::vector<int32_t> ok = {1, 2, 3};
  EXPECT_THROW(m.block(2, pass, TensorView(), arena), std::invalid_argument);
  Gpt2Pass fresh;
  EXPECT_THROW(m.block_backward(0, fresh, TensorView(), arena), std::invalid_argument);
  m.forward(pass, ok, arena);
  std::vector<float> wrong(4 * 16);
  EXPECT_THROW(m.backward(pass, testing::view(wrong, {4, 16}), arena), std::invalid_argument);
}

TEST(Gpt2, NoArenaGrowthAfterWarmUp) {
  Gpt2 m(tiny_config());
  randomize(m, 1);
  const auto ids = some_ids(9, 50, 1);
  auto w = testing::random_vector(9 * 16, 2);
  Arena arena;
  Gpt2Pass pass;
  size_t chunks = 0;
  for (int step = 0; step < 3; ++step) {
    arena.reset();
    m.params().zero_grad();
    m.forward(pass, ids, arena);
    m.backward(pass, testing::view(w, {9, 16}), arena);
    if (step == 1) chunks = arena.chunk_allocations();
  }
  EXPECT_EQ(arena.chunk_allocations(), chunks);
}

}  // namespace
}  // namespace vlmhrl::model
