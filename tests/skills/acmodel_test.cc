// ACModel: parameter count and shapes (docs/design/skill-network.md §1.2, §1.5), and a
// finite-difference check of the whole network's backward over two recurrent steps (BPTT through
// the LSTM memory, with a mask that cuts one sample's memory), in train and in eval mode.
#include "vlmhrl/skills/acmodel.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "vlmhrl/model/rng.h"

namespace vlmhrl::skills {
namespace {

TEST(ACModel, ParameterCountAndShapes) {
  ACModel m(1);
  EXPECT_EQ(m.num_parameters(), kNumParameters);
  EXPECT_EQ(m.num_parameters(), 1270536);
  auto& ps = m.params();
  auto numel = [&](const char* n) { return ps.info(ps.at(n)).numel; };
  EXPECT_EQ(numel("image_conv.0.embedding.weight"), 441 * 128);
  EXPECT_EQ(numel("image_conv.1.weight"), 128 * 128 * 9);
  EXPECT_EQ(numel("word_embedding.weight"), 100 * 128);
  EXPECT_EQ(numel("instr_rnn.weight_ih_l0"), 384 * 128);
  EXPECT_EQ(numel("memory_rnn.weight_hh"), 512 * 128);
  EXPECT_EQ(numel("actor.2.weight"), 7 * 64);
  EXPECT_EQ(numel("critic.2.weight"), 64);
  // Six BatchNorms, each with running mean and variance.
  EXPECT_EQ(m.buffers().count(), 12u);
  EXPECT_EQ(m.buffers().num_parameters(), 12 * 128);
}

TEST(ACModel, InitialisationFollowsTheReference) {
  ACModel m(3);
  auto& ps = m.params();
  // Re-initialised Linears: unit-norm rows, zero bias.
  for (const char* n :
       {"actor.0", "actor.2", "critic.0", "critic.2", "controller_0.weight", "controller_1.bias"}) {
    auto w = ps.value(ps.at(std::string(n) + ".weight"));
    for (int64_t r = 0; r < w.shape[0]; ++r) {
      double s = 0;
      for (int64_t c = 0; c < w.shape[1]; ++c)
        s += double(w.data[r * w.shape[1] + c]) * w.data[r * w.shape[1] + c];
      EXPECT_NEAR(s, 1.0, 1e-4) << n << " row " << r;
    }
    auto b = ps.value(ps.at(std::string(n) + ".bias"));
    for (int64_t i = 0; i < b.numel(); ++i) EXPECT_EQ(b.data[i], 0.0f) << n;
  }
  // Conv weights: U(-1/sqrt(1152), 1/sqrt(1152)); GRU/LSTM: U(-1/sqrt(128), 1/sqrt(128)).
  auto bound = [&](const char* n, double lim) {
    auto t = ps.value(ps.at(n));
    double mx = 0;
    for (int64_t i = 0; i < t.numel(); ++i) mx = std::max(mx, std::abs(double(t.data[i])));
    EXPECT_LE(mx, lim) << n;
    EXPECT_GT(mx, 0.9 * lim) << n;
  };
  bound("image_conv.1.weight", 1.0 / std::sqrt(1152.0));
  bound("controller_1.conv2.bias", 1.0 / std::sqrt(1152.0));
  bound("instr_rnn.weight_hh_l0", 1.0 / std::sqrt(128.0));
  bound("memory_rnn.bias_ih", 1.0 / std::sqrt(128.0));
  // Embeddings N(0,1): sample variance near 1.
  auto e = ps.value(ps.at("image_conv.0.embedding.weight"));
  double s2 = 0;
  for (int64_t i = 0; i < e.numel(); ++i) s2 += double(e.data[i]) * e.data[i];
  EXPECT_NEAR(s2 / e.numel(), 1.0, 0.03);
  // BatchNorm: gamma 1, beta 0, running mean 0, running var 1.
  EXPECT_EQ(ps.value(ps.at("controller_0.bn2.weight")).data[5], 1.0f);
  EXPECT_EQ(ps.value(ps.at("image_conv.2.bias")).data[7], 0.0f);
  auto& bs = m.buffers();
  EXPECT_EQ(bs.value(bs.at("image_conv.5.running_var")).data[3], 1.0f);
  EXPECT_EQ(bs.value(bs.at("controller_1.bn1.running_mean")).data[3], 0.0f);
}

// A tiny batch: 3 samples, instructions of lengths 3, 5, 2 (padded to 5).
struct Fixture {
  static constexpr int B = 3, L = 5;
  std::vector<uint8_t> obs[2];
  std::vector<int32_t> instr{4, 2, 7, 0, 0, 1, 3, 5, 9, 2, 8, 6, 0, 0, 0};
  std::vector<int32_t> lens{3, 5, 2};
  std::vector<float> mem0, mask1{1.0f, 0.0f, 1.0f};
  std::vector<float> wl[2], wv[2], wm;  // loss weights
  Fixture() {
    model::Rng rng(99);
    for (auto& o : obs) {
      o.resize(B * kObsBytes);
      for (int i = 0; i < B * kObsBytes; ++i) {
        const int ch = i % 3;
        o[i] = static_cast<uint8_t>(rng.below(ch == 0 ? 11 : ch == 1 ? 6 : 3));
      }
    }
    mem0.resize(B * kMemorySize);
    for (float& x : mem0) x = rng.uniform(-0.5f, 0.5f);
    for (int s = 0; s < 2; ++s) {
      wl[s].resize(B * kNumActions), wv[s].resize(B);
      for (float& x : wl[s]) x = rng.uniform(-1.0f, 1.0f);
      for (float& x : wv[s]) x = rng.uniform(-1.0f, 1.0f);
    }
    wm.resize(B * kMemorySize);
    for (float& x : wm) x = rng.uniform(-1.0f, 1.0f);
  }
  StepInput input(int step, const float* memory) {
    StepInput in;
    in.batch = B;
    in.obs = obs[step].data();
    in.instr = instr.data();
    in.instr_len = lens.data();
    in.instr_max_len = L;
    in.memory = memory;
    in.mask = step == 1 ? mask1.data() : nullptr;
    return in;
  }
};

// loss = sum_s (wl_s . logits_s + wv_s . value_s) + wm . memory_out_1, two steps.
double run_loss(ACModel& m, Fixture& f, StepCache* caches, bool train) {
  m.forward(f.input(0, f.mem0.data()), caches[0], train);
  m.forward(f.input(1, caches[0].memory_out.data()), caches[1], train);
  double l = 0;
  for (int s = 0; s < 2; ++s) {
    for (size_t i = 0; i < f.wl[s].size(); ++i) l += double(caches[s].logits[i]) * f.wl[s][i];
    for (size_t i = 0; i < f.wv[s].size(); ++i) l += double(caches[s].value[i]) * f.wv[s][i];
  }
  for (size_t i = 0; i < f.wm.size(); ++i) l += double(caches[1].memory_out[i]) * f.wm[i];
  return l;
}

void check_gradients(bool train) {
  ACModel m(5);
  // F(4x4)'s rounding, divided by the step, would be the quotients' noise: check through
  // F(2x2); BatchTilesGiveTheSameGradients ties the F(4x4) backward to this one.
  m.set_batch_conv_tile(model::WinogradTile::kF2x2);
  // Perturb the BatchNorm affine parameters and the running statistics away from their init
  // so every term of the BN backward is exercised.
  model::Rng rng(7);
  auto& ps = m.params();
  for (const auto& info : ps.infos()) {
    if (info.name.find("bn") != std::string::npos || info.name.find("image_conv.2") == 0 ||
        info.name.find("image_conv.5") == 0) {
      float* p = ps.data() + info.offset;
      for (int64_t i = 0; i < info.numel; ++i) p[i] += rng.uniform(-0.3f, 0.3f);
    }
  }
  auto& bs = m.buffers();
  for (const auto& info : bs.infos()) {
    float* p = bs.data() + info.offset;
    const bool var = info.name.find("running_var") != std::string::npos;
    for (int64_t i = 0; i < info.numel; ++i)
      p[i] = var ? rng.uniform(0.5f, 2.0f) : rng.uniform(-0.3f, 0.3f);
  }
  m.params_changed();
  std::vector<float> saved_buffers(bs.data(), bs.data() + bs.size());
  Fixture f;
  StepCache caches[2];
  auto loss = [&]() {
    // Train mode updates the running statistics; restore them so every evaluation is alike.
    std::copy(saved_buffers.begin(), saved_buffers.end(), bs.data());
    m.params_changed();
    return run_loss(m, f, caches, train);
  };
  loss();
  ps.zero_grad();
  std::vector<float> dmem(Fixture::B * kMemorySize, 0.0f);
  m.backward(caches[1], f.wl[1].data(), f.wv[1].data(), f.wm.data(), dmem.data());
  std::vector<float> dmem0(Fixture::B * kMemorySize, 0.0f);
  m.backward(caches[0], f.wl[0].data(), f.wv[0].data(), dmem.data(), dmem0.data());
  std::vector<float> grads(ps.grads(), ps.grads() + ps.size());

  const double l0 = loss();
  // A few coordinates of every tensor: the largest-gradient one plus random ones.
  model::Rng pick(11);
  int checked = 0, skipped = 0;
  for (const auto& info : ps.infos()) {
    std::vector<int64_t> idx;
    int64_t best = 0;
    for (int64_t i = 1; i < info.numel; ++i) {
      if (std::abs(grads[info.offset + i]) > std::abs(grads[info.offset + best])) best = i;
    }
    idx.push_back(best);
    for (int k = 0; k < 3; ++k) idx.push_back(static_cast<int64_t>(pick.below(info.numel)));
    if (const char* all = std::getenv("GC_ALL"); all && info.name == all) {
      idx.clear();
      for (int64_t i = 0; i < info.numel; ++i) idx.push_back(i);
    }
    for (int64_t i : idx) {
      float* p = ps.data() + info.offset + i;
      const float x0 = *p;
      // Central differences at h and h/2. ReLU, max-pool and BN kinks make a difference
      // quotient meaningless where an activation changes sign inside [x-h, x+h]; such a
      // coordinate shows as disagreement between the two estimates and is skipped (counted).
      double one_sided_gap = 0;  // |forward - backward| quotient at the last h
      auto central = [&](double h) {
        const double hp = static_cast<double>(static_cast<float>(x0 + h)) - x0;
        const double hm = x0 - static_cast<double>(static_cast<float>(x0 - h));
        *p = static_cast<float>(x0 + h);
        const double lp = loss();
        *p = static_cast<float>(x0 - h);
        const double lm = loss();
        *p = x0;
        one_sided_gap = std::abs((lp - l0) / hp - (l0 - lm) / hm);
        return (lp - lm) / (hp + hm);
      };
      const double h = 2e-3 * std::max(1.0f, std::abs(x0));
      const double n1 = central(h), n2 = central(h / 2);
      const double ana = grads[info.offset + i];
      const double tol = 2e-3 + 3e-2 * std::max(std::abs(n2), std::abs(ana));
      // A kink closer to x0 than h/2 biases both central estimates alike; the forward and
      // backward quotients then disagree by the slope jump, which is how it is detected.
      if (std::abs(n1 - n2) > tol || one_sided_gap > tol) {
        ++skipped;
        continue;
      }
      // Kinks crossed inside the interval bias the estimate linearly in h; the Richardson
      // combination 2 n(h/2) - n(h) removes that term.
      const double rich = 2 * n2 - n1;
      const double err = std::min(std::abs(ana - n2), std::abs(ana - rich));
      EXPECT_LE(err, tol) << info.name << "[" << i << "] " << (train ? "train" : "eval")
                          << ": analytic " << ana << ", numeric " << n1 << " (h) " << n2
                          << " (h/2)";
      ++checked;
    }
  }
  loss();
  // 44 tensors x 4 coordinates; only a few may sit on a kink.
  EXPECT_GE(checked, 4 * 44 - 12) << skipped << " coordinates skipped";
  // The memory input gradient (through step 1's mask) also matches.
  for (int i : {3, 130, 256 + 5, 2 * 256 + 200}) {
    const float x0 = f.mem0[i];
    const double h = 1e-2;
    f.mem0[i] = static_cast<float>(x0 + h);
    const double lp = loss();
    f.mem0[i] = static_cast<float>(x0 - h);
    const double lm = loss();
    f.mem0[i] = x0;
    const double num = (lp - lm) / (2 * h);
    EXPECT_NEAR(dmem0[i], num, 2e-3 + 3e-2 * std::abs(num)) << "memory[" << i << "]";
  }
}

TEST(ACModel, GradientsMatchFiniteDifferencesTrainMode) {
  check_gradients(true);
}
TEST(ACModel, GradientsMatchFiniteDifferencesEvalMode) {
  check_gradients(false);
}

// The default F(4x4) convolutions give the gradients of the F(2x2) ones (which the
// finite-difference checks above verify) within their rounding.
TEST(ACModel, BatchTilesGiveTheSameGradients) {
  for (const bool train : {true, false}) {
    std::vector<float> grads[2];
    for (const model::WinogradTile tile :
         {model::WinogradTile::kF2x2, model::WinogradTile::kF4x4}) {
      ACModel m(5);
      m.set_batch_conv_tile(tile);
      Fixture f;
      StepCache caches[2];
      run_loss(m, f, caches, train);
      m.params().zero_grad();
      std::vector<float> dmem(Fixture::B * kMemorySize, 0.0f);
      m.backward(caches[1], f.wl[1].data(), f.wv[1].data(), f.wm.data(), dmem.data());
      std::vector<float> dmem0(Fixture::B * kMemorySize, 0.0f);
      m.backward(caches[0], f.wl[0].data(), f.wv[0].data(), dmem.data(), dmem0.data());
      grads[tile == model::WinogradTile::kF4x4].assign(m.params().grads(),
                                                       m.params().grads() + m.params().size());
    }
    double scale = 0.0, worst = 0.0;
    for (size_t i = 0; i < grads[0].size(); ++i) {
      scale = std::max(scale, static_cast<double>(std::abs(grads[0][i])));
      worst = std::max(worst, static_cast<double>(std::abs(grads[1][i] - grads[0][i])));
    }
    std::printf("%s: F(4x4) gradients within %.2e of the largest (%.3g)\n",
                train ? "train" : "eval", worst / scale, scale);
    EXPECT_LE(worst, 1e-4 * scale) << (train ? "train" : "eval");
  }
}

TEST(ACModel, MaskZeroEqualsZeroMemoryAndEvalIsBatchIndependent) {
  ACModel m(2);
  Fixture f;
  StepCache a, b;
  std::vector<float> zeros(Fixture::B * kMemorySize, 0.0f);
  std::vector<float> mask0(Fixture::B, 0.0f);
  StepInput in = f.input(0, f.mem0.data());
  in.mask = mask0.data();
  m.forward(in, a, false);
  StepInput in0 = f.input(0, zeros.data());
  m.forward(in0, b, false);
  for (size_t i = 0; i < a.logits.size(); ++i) EXPECT_EQ(a.logits[i], b.logits[i]);
  // Eval mode: sample 1 alone gives the same output as inside the batch.
  StepCache one;
  StepInput s1;
  s1.batch = 1;
  s1.obs = f.obs[0].data() + kObsBytes;
  std::vector<int32_t> words{1, 3, 5, 9, 2};
  int32_t len = 5;
  s1.instr = words.data();
  s1.instr_len = &len;
  s1.instr_max_len = 5;
  m.forward(s1, one, false);
  for (int k = 0; k < kNumActions; ++k) {
    EXPECT_NEAR(one.logits[k], b.logits[kNumActions + k], 1e-4);
  }
  // Padding does not change a short instruction's embedding: sample 2 (length 2) alone.
  StepInput s2 = s1;
  s2.obs = f.obs[0].data() + 2 * kObsBytes;
  std::vector<int32_t> w2{8, 6};
  int32_t len2 = 2;
  s2.instr = w2.data();
  s2.instr_len = &len2;
  s2.instr_max_len = 2;
  m.forward(s2, one, false);
  for (int k = 0; k < kNumActions; ++k) {
    EXPECT_NEAR(one.logits[k], b.logits[2 * kNumActions + k], 1e-4);
  }
}

// set_critic_trunk_gradient(false): the value gradient trains the critic head only. With a
// value-only loss every parameter outside critic.* gets zero gradient, the critic head gets
// exactly the full-backward gradient, and the policy-only gradient is unchanged.
TEST(ACModel, DetachedCriticTrainsTheCriticHeadOnly) {
  ACModel m(8);
  Fixture f;
  StepCache c;
  auto& ps = m.params();
  auto grads_of = [&](bool attached, bool with_logits, bool with_value) {
    m.set_critic_trunk_gradient(attached);
    m.forward(f.input(0, f.mem0.data()), c, /*train=*/true);
    ps.zero_grad();
    m.backward(c, with_logits ? f.wl[0].data() : nullptr, with_value ? f.wv[0].data() : nullptr,
               nullptr, nullptr);
    m.set_critic_trunk_gradient(true);
    return std::vector<float>(ps.grads(), ps.grads() + ps.size());
  };
  const auto full_v = grads_of(true, false, true);
  const auto head_v = grads_of(false, false, true);
  const auto full_pv = grads_of(true, true, true);
  const auto head_pv = grads_of(false, true, true);
  const auto pol = grads_of(true, true, false);
  int64_t trunk_nonzero = 0, head_params = 0;
  for (const auto& info : ps.infos()) {
    const bool head = info.name.rfind("critic.", 0) == 0;
    for (int64_t i = 0; i < info.numel; ++i) {
      const size_t k = static_cast<size_t>(info.offset + i);
      if (head) {
        ++head_params;
        EXPECT_EQ(head_v[k], full_v[k]) << info.name;
      } else {
        EXPECT_EQ(head_v[k], 0.0f) << info.name;
        trunk_nonzero += full_v[k] != 0.0f;
        // Policy + detached value == policy alone outside the critic head.
        EXPECT_NEAR(head_pv[k], pol[k], 1e-6f + 1e-5f * std::abs(pol[k])) << info.name;
      }
    }
  }
  EXPECT_EQ(head_params, 64 * 128 + 64 + 64 + 1);
  EXPECT_GT(trunk_nonzero, 100000);  // attached, the value loss reaches the trunk
  EXPECT_NE(full_pv, head_pv);
}

}  // namespace
}  // namespace vlmhrl::skills
