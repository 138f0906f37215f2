// A tiny transformer-style policy trained for a few steps on the engine: whole-network
// finite-difference check, and bitwise reproducibility of training steps (single-thread mode,
// and with the pool). Also shows how a network wires ops, arenas and the registry together.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <vector>

#include "gradcheck.h"
#include "vlmhrl/model/arena.h"
#include "vlmhrl/model/ops.h"
#include "vlmhrl/model/optim.h"
#include "vlmhrl/model/params.h"
#include "vlmhrl/model/rng.h"
#include "vlmhrl/model/threads.h"

namespace vlmhrl::model {
namespace {

// ids [T] -> wte + wpe -> LN -> qkv (Conv1D layout) -> causal attention -> proj -> residual
// -> LN -> gelu MLP -> residual -> head (nn.Linear layout) at the last token -> categorical.
struct TinyNet {
  static constexpr int64_t V = 11, T = 6, C = 8, NH = 2, A = 5;
  ParamStore ps;
  ParamStore::Id wte, wpe, ln1w, ln1b, qkvw, qkvb, projw, ln2w, ln2b, fcw, fcb, outw, headw, headb;
  Arena acts, grads;

  explicit TinyNet(uint64_t seed) {
    wte = ps.add("wte", {V, C});
    wpe = ps.add("wpe", {T, C});
    ln1w = ps.add("ln1.weight", {C});
    ln1b = ps.add("ln1.bias", {C});
    qkvw = ps.add("attn.c_attn.weight", {C, 3 * C});
    qkvb = ps.add("attn.c_attn.bias", {3 * C});
    projw = ps.add("attn.c_proj.weight", {C, C});
    ln2w = ps.add("ln2.weight", {C});
    ln2b = ps.add("ln2.bias", {C});
    fcw = ps.add("mlp.c_fc.weight", {C, 2 * C});
    fcb = ps.add("mlp.c_fc.bias", {2 * C});
    outw = ps.add("mlp.c_proj.weight", {2 * C, C});
    headw = ps.add("head.weight", {A, C});
    headb = ps.add("head.bias", {A});
    ps.finalize();
    Rng rng(seed);
    for (auto id : {wte, wpe, qkvw, qkvb, projw, fcw, fcb, outw}) {
      init_normal(ps.value(id), rng, 0.0f, 0.5f);
    }
    init_constant(ps.value(ln1w), 1.0f);
    init_constant(ps.value(ln2w), 1.0f);
    init_row_normalized(ps.value(headw), rng);
  }

  // Forward and (optionally) backward; returns the loss
  // L = -logpi(action) - 0.01 H at the last token.
  double step(const std::vector<int32_t>& ids, int32_t action, bool backward) {
    acts.reset();
    TensorView x0 = acts.alloc({T, C}), ln1 = acts.alloc({T, C}), m1 = acts.alloc({T}),
               r1 = acts.alloc({T}), qkv = acts.alloc({T, 3 * C}), att = acts.alloc({NH, T, T}),
               ao = acts.alloc({T, C}), proj = acts.alloc({T, C}), x1 = acts.alloc({T, C}),
               ln2 = acts.alloc({T, C}), m2 = acts.alloc({T}), r2 = acts.alloc({T}),
               fc = acts.alloc({T, 2 * C}), ge = acts.alloc({T, 2 * C}), mo = acts.alloc({T, C}),
               x2 = acts.alloc({T, C}), logits = acts.alloc({1, A}), logp = acts.alloc({1, A}),
               lpa = acts.alloc({1}), ent = acts.alloc({1});
    std::vector<int32_t> pos(T);
    for (int64_t t = 0; t < T; ++t) pos[t] = static_cast<int32_t>(t);
    embedding_forward(x0, ids, ps.value(wte));
    embedding_forward(x0, pos, ps.value(wpe), true);
    layernorm_forward(ln1, m1, r1, x0, ps.value(ln1w), ps.value(ln1b));
    linear_forward(qkv, ln1, ps.value(qkvw), ps.value(qkvb), WeightLayout::kInOut);
    causal_attention_forward(ao, att, qkv, NH);
    linear_forward(proj, ao, ps.value(projw), TensorView(), WeightLayout::kInOut);
    residual_forward(x1, x0, proj);
    layernorm_forward(ln2, m2, r2, x1, ps.value(ln2w), ps.value(ln2b));
    linear_forward(fc, ln2, ps.value(fcw), ps.value(fcb), WeightLayout::kInOut);
    gelu_forward(ge, fc, GeluKind::kTanh);
    linear_forward(mo, ge, ps.value(outw), TensorView(), WeightLayout::kInOut);
    residual_forward(x2, x1, mo);
    TensorView last = x2.row_range(T - 1, T);
    linear_forward(logits, last, ps.value(headw), ps.value(headb));
    std::vector<int32_t> act = {action};
    categorical_forward(logp, lpa, ent, logits, act);
    const double loss = -static_cast<double>(lpa.data[0]) - 0.01 * ent.data[0];
    if (!backward) return loss;

    grads.reset();
    TensorView dx0 = grads.alloc_zero({T, C}), dln1 = grads.alloc_zero({T, C}),
               dqkv = grads.alloc_zero({T, 3 * C}), dao = grads.alloc_zero({T, C}),
               dproj = grads.alloc_zero({T, C}), dx1 = grads.alloc_zero({T, C}),
               dln2 = grads.alloc_zero({T, C}), dfc = grads.alloc_zero({T, 2 * C}),
               dge = grads.alloc_zero({T, 2 * C}), dmo = grads.alloc_zero({T, C}),
               dx2 = grads.alloc_zero({T, C}), dlogits = grads.alloc_zero({1, A}),
               dlpa = grads.alloc({1}), dent = grads.alloc({1});
    dlpa.data[0] = -1.0f;
    dent.data[0] = -0.01f;
    categorical_backward(dlogits, dlpa, dent, logp, act);
    linear_backward(dx2.row_range(T - 1, T), ps.grad(headw), ps.grad(headb), dlogits, last,
                    ps.value(headw));
    residual_backward(dx1, dmo, dx2);
    linear_backward(dge, ps.grad(outw), TensorView(), dmo, ge, ps.value(outw),
                    WeightLayout::kInOut);
    gelu_backward(dfc, dge, fc, GeluKind::kTanh);
    linear_backward(dln2, ps.grad(fcw), ps.grad(fcb), dfc, ln2, ps.value(fcw),
                    WeightLayout::kInOut);
    layernorm_backward(dx1, ps.grad(ln2w), ps.grad(ln2b), dln2, x1, ps.value(ln2w), m2, r2);
    residual_backward(dx0, dproj, dx1);
    linear_backward(dao, ps.grad(projw), TensorView(), dproj, ao, ps.value(projw),
                    WeightLayout::kInOut);
    causal_attention_backward(dqkv, dao, qkv, att, NH);
    linear_backward(dln1, ps.grad(qkvw), ps.grad(qkvb), dqkv, ln1, ps.value(qkvw),
                    WeightLayout::kInOut);
    layernorm_backward(dx0, ps.grad(ln1w), ps.grad(ln1b), dln1, x0, ps.value(ln1w), m1, r1);
    embedding_backward(ps.grad(wte), dx0, ids);
    embedding_backward(ps.grad(wpe), dx0, pos);
    return loss;
  }
};

const std::vector<int32_t> kIds = {3, 1, 4, 1, 5, 9};

TEST(TinyNet, WholeNetworkGradientMatchesFiniteDifferences) {
  TinyNet net(5);
  net.ps.zero_grad();
  net.step(kIds, 2, true);
  std::vector<float> analytic(net.ps.grads(), net.ps.grads() + net.ps.size());
  auto loss = [&] { return net.step(kIds, 2, false); };
  testing::GradcheckOptions opt;
  opt.step = 3e-3;
  opt.max_checks = 300;
  EXPECT_GRADCHECK(testing::gradcheck("tiny net, all parameters", loss, net.ps.data(),
                                      net.ps.size(), analytic.data(), opt));
}

TEST(TinyNet, FrozenParametersGetNoGradientAndDoNotMove) {
  TinyNet net(6);
  net.ps.set_frozen_prefix("attn.", true);
  Adam opt(net.ps, AdamConfig{});
  net.ps.zero_grad();
  net.step(kIds, 1, true);
  const auto qkv = net.ps.at("attn.c_attn.weight");
  const std::vector<float> before(net.ps.value(qkv).data,
                                  net.ps.value(qkv).data + net.ps.value(qkv).numel());
  for (int64_t i = 0; i < net.ps.value(qkv).numel(); ++i) {
    EXPECT_EQ(net.ps.grad_storage(qkv).data[i], 0.0f);
  }
  opt.step();
  EXPECT_EQ(0, std::memcmp(before.data(), net.ps.value(qkv).data, before.size() * sizeof(float)));
  double moved = 0;  // trainable parameters did move
  const auto head = net.ps.at("head.weight");
  for (int64_t i = 0; i < net.ps.value(head).numel(); ++i) {
    moved += std::abs(net.ps.grad(head).data[i]);
  }
  EXPECT_GT(moved, 0.0);
}

std::vector<float> train(int threads, uint64_t seed, size_t* chunk_growth) {
  set_num_threads(threads);
  TinyNet net(seed);
  AdamConfig cfg;
  cfg.lr = 1e-2f;
  Adam opt(net.ps, cfg);
  Rng data(seed + 1);
  size_t chunks_after_first = 0;
  for (int s = 0; s < 4; ++s) {
    std::vector<int32_t> ids(TinyNet::T);
    for (auto& id : ids) id = static_cast<int32_t>(data.below(TinyNet::V));
    net.ps.zero_grad();
    net.step(ids, static_cast<int32_t>(data.below(TinyNet::A)), true);
    clip_grad_norm(net.ps, 0.5);
    opt.step();
    if (s == 1) chunks_after_first = net.acts.chunk_allocations() + net.grads.chunk_allocations();
  }
  *chunk_growth = net.acts.chunk_allocations() + net.grads.chunk_allocations() - chunks_after_first;
  set_num_threads(2);
  return {net.ps.data(), net.ps.data() + net.ps.size()};
}

TEST(TinyNet, SingleThreadTrainingStepsAreBitwiseReproducible) {
  size_t g1 = 0, g2 = 0;
  const auto a = train(1, 77, &g1);
  const auto b = train(1, 77, &g2);
  ASSERT_EQ(a.size(), b.size());
  EXPECT_EQ(0, std::memcmp(a.data(), b.data(), a.size() * sizeof(float)));
  EXPECT_EQ(g1, 0u);  // arenas allocate nothing after warm-up
  const auto c = train(1, 78, &g2);
  EXPECT_NE(0, std::memcmp(a.data(), c.data(), a.size() * sizeof(float)));
}

TEST(TinyNet, ThreadedTrainingStepsAreBitwiseReproducible) {
  size_t g = 0;
  const auto a = train(2, 91, &g);
  const auto b = train(2, 91, &g);
  EXPECT_EQ(0, std::memcmp(a.data(), b.data(), a.size() * sizeof(float)));
}

#if defined(__AVX512F__)
// With our own GEMM every op splits work without changing any sum's order.
TEST(TinyNet, OneAndTwoThreadsGiveTheSameBits) {
  size_t g = 0;
  const auto a = train(1, 93, &g);
  const auto b = train(2, 93, &g);
  EXPECT_EQ(0, std::memcmp(a.data(), b.data(), a.size() * sizeof(float)));
}
#endif

}  // namespace
}  // namespace vlmhrl::model
