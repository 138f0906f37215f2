// The high-level PPO on a tiny model: rollout log-probabilities equal the epoch-0 update
// log-probabilities (dropout off, BatchNorm on running statistics), iterations stay finite and
// move the parameters, a checkpoint round trip reproduces the next iteration exactly, and a run
// writes the CSV log and resumes.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "tiny_model.h"
#include "vlmhrl/agent/observation_images.h"
#include "vlmhrl/agent/trainer.h"
#include "vlmhrl/env/env.h"

namespace vlmhrl::agent {
namespace {

namespace fs = std::filesystem;

HrlTrainConfig tiny_train_config(uint64_t seed = 7) {
  HrlTrainConfig c;
  c.level = "DiscoverHiddenBallBlueBoxR2";
  c.seed = seed;
  c.episodes_per_iteration = 2;
  c.ppo.minibatch_episodes = 2;
  c.ppo.epochs = 2;
  c.lr = 1e-3f;
  c.eval_episodes = 2;
  c.customize_model = [](model::FlamingoConfig& m) { testing::make_tiny(m); };
  return c;
}

fs::path temp_dir(const std::string& name) {
  const fs::path d = fs::temp_directory_path() / ("vlmhrl_agent_test_" + name);
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

std::vector<float> params_of(model::FlamingoPolicy& p) {
  return std::vector<float>(p.params().data(), p.params().data() + p.params().size());
}

TEST(HrlPpo, RolloutLogProbabilitiesEqualEpochZeroUpdate) {
  HrlTrainer t(tiny_train_config());
  AgentRng rng(11);
  model::Arena arena;
  std::vector<HrlEpisode> eps;
  OracleSkillExecutor oracle;
  for (uint64_t s = 0; s < 3; ++s) {
    eps.push_back(collect_episode(t.policy(), t.tokenizer(), t.level(), 100 + s, t.actions(),
                                  oracle, HrlTrainConfig{}.rollout, &rng, arena));
    compute_advantages(eps.back(), 0.99f, 0.99f);
  }
  model::Adam adam(t.policy().params(), model::AdamConfig{});
  HrlPpo ppo(t.policy(), adam, PpoConfig{}, t.actions().mask());
  std::vector<HrlEpisode*> batch;
  for (auto& e : eps) batch.push_back(&e);
  const MinibatchStats s = ppo.update_minibatch(batch);
  ASSERT_EQ(s.logp.size(), eps.size());
  int compared = 0;
  for (size_t j = 0; j < eps.size(); ++j) {
    ASSERT_EQ(s.logp[j].size(), eps[j].logp_old.size());
    for (size_t k = 0; k < s.logp[j].size(); ++k, ++compared)
      EXPECT_NEAR(s.logp[j][k], eps[j].logp_old[k], 1e-4) << "episode " << j << " subgoal " << k;
  }
  EXPECT_GT(compared, 3);
  // At ratio 1 the clipped policy loss is -sum_i w_i A_i.
  const auto w = eq1_weights(
      std::vector<int>{eps[0].num_subgoals(), eps[1].num_subgoals(), eps[2].num_subgoals()});
  double expected = 0;
  for (size_t j = 0; j < eps.size(); ++j)
    for (size_t k = 0; k < w[j].size(); ++k) expected -= w[j][k] * eps[j].advantages[k];
  EXPECT_NEAR(s.terms.policy, expected, 1e-3 * (1 + std::fabs(expected)));
}

// Gradients of a PPO-like loss on one collected episode (same inputs give the same gradients).
void episode_gradients(model::FlamingoPolicy& p, const HrlEpisode& ep,
                       std::span<const uint8_t> mask, model::Arena& arena) {
  arena.reset();
  p.zero_grad();
  model::FlamingoEncodePass enc;
  std::vector<int32_t> index(ep.history.media.size());
  for (size_t m = 0; m < index.size(); ++m) index[m] = static_cast<int32_t>(m);
  const model::TensorView lat = p.encode_images(enc, ep.images, index, arena, true);
  const model::TensorView dlat = arena.alloc_zero({lat.dim(0), lat.dim(1), lat.dim(2)});
  const int K = ep.num_subgoals();
  model::FlamingoEpisode fe{ep.history.ids, ep.history.media_locations,
                            std::span<const int32_t>(ep.history.decision_positions).first(K), mask};
  model::FlamingoEpisodePass pass;
  const model::FlamingoOutputs out = p.forward(pass, fe, lat, arena);
  const model::TensorView dlogits = arena.alloc({K, out.logp.dim(1)});
  const model::TensorView dvalue = arena.alloc({K});
  const std::vector<float> w(static_cast<size_t>(K), 1.0f / static_cast<float>(K));
  std::vector<float> adv(static_cast<size_t>(K), 1.0f), ret(static_cast<size_t>(K), 2.0f);
  std::vector<float> lp_old(static_cast<size_t>(K), -1.0f), v_old(static_cast<size_t>(K), 0.5f);
  const EpisodeTargets t{ep.actions, lp_old, v_old, adv, ret};
  eq1_episode_loss(out.logp, out.entropy, out.value, t, w, LossCoefs{}, dlogits, dvalue, arena);
  p.backward(pass, dlogits, dvalue, dlat, arena);
  p.encode_backward(enc, dlat, arena);
}

TEST(SparseRowAdam, EqualsDenseClipAndAdamBitForBit) {
  HrlTrainer t(tiny_train_config());
  AgentRng rng(5);
  model::Arena arena;
  OracleSkillExecutor oracle;
  std::vector<HrlEpisode> eps;
  for (uint64_t s = 0; s < 3; ++s)
    eps.push_back(collect_episode(t.policy(), t.tokenizer(), t.level(), 300 + s, t.actions(),
                                  oracle, HrlTrainConfig{}.rollout, &rng, arena));
  const model::FlamingoConfig mc = t.policy().config();
  model::FlamingoPolicy dense_p(mc, 9), sparse_p(mc, 9);
  model::AdamConfig ac;
  ac.lr = 1e-2f;
  model::Adam dense_adam(dense_p.params(), ac), sparse_adam(sparse_p.params(), ac);
  auto sparse = std::make_unique<SparseRowAdam>(sparse_p, sparse_adam);
  const size_t n = dense_p.params().size();
  for (int step = 0; step < 6; ++step) {
    const HrlEpisode& ep = eps[static_cast<size_t>(step) % eps.size()];
    episode_gradients(dense_p, ep, t.actions().mask(), arena);
    episode_gradients(sparse_p, ep, t.actions().mask(), arena);
    const double max_norm = step % 2 == 0 ? 1e-3 : 1e6;  // clipping on, then off
    const double n1 = model::clip_grad_norm(dense_p.params(), max_norm);
    const double n2 = sparse->clip_grad_norm(max_norm);
    EXPECT_EQ(n1, n2) << "step " << step;
    dense_adam.step();
    sparse->step();
    if (step == 2) {  // as after a checkpoint load: a new object rebuilds its rows from m and v
      const size_t rows = sparse->active_rows().size();
      sparse = std::make_unique<SparseRowAdam>(sparse_p, sparse_adam);
      sparse->clip_grad_norm(1e9);  // syncs; the gradient is unchanged (no clipping)
      EXPECT_EQ(sparse->active_rows().size(), rows);
    }
    EXPECT_EQ(sparse_adam.steps(), dense_adam.steps());
    ASSERT_EQ(0, std::memcmp(dense_p.params().data(), sparse_p.params().data(), n * 4))
        << "step " << step;
    ASSERT_EQ(0, std::memcmp(dense_adam.m(), sparse_adam.m(), n * 4)) << "step " << step;
    ASSERT_EQ(0, std::memcmp(dense_adam.v(), sparse_adam.v(), n * 4)) << "step " << step;
  }
  // Only a handful of the 50257 embedding rows were ever touched.
  EXPECT_GT(sparse->active_rows().size(), 5u);
  EXPECT_LT(sparse->active_rows().size(), 200u);
}

TEST(HrlPpo, TrimmingAfterTheLastDecisionChangesNothing) {
  HrlTrainer t(tiny_train_config());
  AgentRng rng(13);
  model::Arena arena;
  OracleSkillExecutor oracle;
  std::vector<HrlEpisode> eps;
  for (uint64_t s = 0; s < 3; ++s) {
    eps.push_back(collect_episode(t.policy(), t.tokenizer(), t.level(), 500 + s, t.actions(),
                                  oracle, HrlTrainConfig{}.rollout, &rng, arena));
    compute_advantages(eps.back(), 0.99f, 0.99f);
  }
  std::vector<HrlEpisode*> batch;
  for (auto& e : eps) {
    batch.push_back(&e);
    // The last subgoal's tokens and images are there to be trimmed.
    EXPECT_LT(e.history.decision_positions[e.num_subgoals() - 1] + 1,
              static_cast<int32_t>(e.history.ids.size()));
  }
  const model::FlamingoConfig mc = t.policy().config();
  ASSERT_EQ(mc.vision.bn_mode, model::BnMode::kRunningStats);
  model::FlamingoPolicy p1(mc, 4), p2(mc, 4);
  for (model::FlamingoPolicy* p : {&p1, &p2})
    for (const auto& g : p->xattn()) {  // open gates: the media path carries gradient
      p->params().value(g.attn_gate()).data[0] = 0.3f;
      p->params().value(g.ff_gate()).data[0] = 0.3f;
    }
  model::Adam a1(p1.params(), model::AdamConfig{}), a2(p2.params(), model::AdamConfig{});
  PpoConfig full, trimmed;
  full.trim_after_last_decision = false;
  HrlPpo u1(p1, a1, full, t.actions().mask()), u2(p2, a2, trimmed, t.actions().mask());
  const MinibatchStats s1 = u1.update_minibatch(batch), s2 = u2.update_minibatch(batch);
  EXPECT_NEAR(s1.terms.loss, s2.terms.loss, 1e-5 * (1 + std::fabs(s1.terms.loss)));
  EXPECT_NEAR(s1.grad_norm, s2.grad_norm, 1e-4 * (1 + s1.grad_norm));
  for (size_t j = 0; j < eps.size(); ++j)
    for (size_t k = 0; k < s1.logp[j].size(); ++k) EXPECT_NEAR(s1.logp[j][k], s2.logp[j][k], 1e-5);
}

TEST(HrlPpo, EpisodesCarryConsistentRecords) {
  HrlTrainer t(tiny_train_config());
  AgentRng rng(3);
  model::Arena arena;
  OracleSkillExecutor oracle;
  const HrlEpisode ep = collect_episode(t.policy(), t.tokenizer(), t.level(), 42, t.actions(),
                                        oracle, HrlTrainConfig{}.rollout, &rng, arena);
  const int K = ep.num_subgoals();
  ASSERT_GT(K, 0);
  EXPECT_EQ(ep.history.media.size() * kObservationBytes, ep.images.size());
  EXPECT_EQ(ep.history.media.size(), static_cast<size_t>(1 + 2 * K));  // abstract history
  int frames = 0;
  for (int k = 0; k < K; ++k) {
    frames += ep.steps[k];
    EXPECT_LE(ep.steps[k], 16);
    if (ep.outcomes[k] == SubgoalOutcome::kFailure) {
      EXPECT_EQ(ep.steps[k], 16);
    }
    if (k + 1 < K) {
      EXPECT_EQ(ep.rewards[k], 0.0f);
    }
  }
  EXPECT_EQ(frames, ep.frames);
  EXPECT_FLOAT_EQ(ep.rewards.back(), 20.0f * static_cast<float>(ep.raw_return));
  EXPECT_EQ(ep.success, ep.raw_return > 0);
}

TEST(HrlTrainer, IterationsAreFiniteAndMoveTheParameters) {
  HrlTrainer t(tiny_train_config());
  const std::vector<float> before = params_of(t.policy());
  for (int i = 0; i < 3; ++i) {
    const IterationStats s = t.iterate();
    EXPECT_TRUE(std::isfinite(s.update.terms.loss));
    EXPECT_TRUE(std::isfinite(s.update.grad_norm));
    EXPECT_EQ(s.update.minibatches, 2);  // 2 epochs x 1 minibatch
    EXPECT_GT(s.frames, 0);
  }
  const std::vector<float> after = params_of(t.policy());
  double moved = 0;
  for (size_t i = 0; i < after.size(); ++i) {
    ASSERT_TRUE(std::isfinite(after[i]));
    moved += std::fabs(after[i] - before[i]);
  }
  EXPECT_GT(moved, 0.0);
  EXPECT_EQ(t.iterations(), 3);
  EXPECT_EQ(t.episodes(), 6);
}

// A policy on pixels: every observation reaches it as the agent's-eye view rendered at
// rgb_size (ObservationImages), the rollout's log-probabilities equal the update's, and
// training iterations stay finite.
TEST(HrlTrainer, RgbObservationsTrainThroughTheRgbEncoder) {
  HrlTrainConfig c = tiny_train_config();
  c.observations = model::VisionInput::kRgb;
  c.rgb_size = 28;
  HrlTrainer t(c);
  ASSERT_EQ(t.policy().config().vision.input, model::VisionInput::kRgb);
  ASSERT_EQ(t.policy().config().image_bytes(), 28 * 28 * 3);
  AgentRng rng(3);
  model::Arena arena;
  OracleSkillExecutor oracle;
  HrlEpisode ep = collect_episode(t.policy(), t.tokenizer(), t.level(), 42, t.actions(), oracle,
                                  c.rollout, &rng, arena);
  ASSERT_EQ(ep.images.size(), ep.history.media.size() * 28 * 28 * 3);
  // The first image is the rendering of the level's first observation.
  env::Env e;
  t.level().reset(e, 42);
  std::vector<uint8_t> obs0(kObservationBytes);
  e.observe(obs0.data());
  const std::vector<uint8_t> img0 = ObservationImages(t.policy().config()).of(obs0);
  EXPECT_TRUE(std::equal(img0.begin(), img0.end(), ep.images.begin()));
  compute_advantages(ep, 0.99f, 0.99f);
  model::Adam adam(t.policy().params(), model::AdamConfig{});
  HrlPpo ppo(t.policy(), adam, PpoConfig{}, t.actions().mask());
  HrlEpisode* batch[] = {&ep};
  const MinibatchStats s = ppo.update_minibatch(batch);
  for (size_t k = 0; k < ep.logp_old.size(); ++k) EXPECT_NEAR(s.logp[0][k], ep.logp_old[k], 1e-4);
  for (int i = 0; i < 2; ++i) {
    const IterationStats it = t.iterate();
    EXPECT_TRUE(std::isfinite(it.update.terms.loss));
    EXPECT_GT(it.frames, 0);
  }
  EXPECT_GE(t.evaluate(2).return_mean, 0.0);
}

TEST(HrlTrainer, CheckpointRoundTripGivesTheSameNextIteration) {
  const fs::path dir = temp_dir("ckpt");
  HrlTrainer a(tiny_train_config());
  a.iterate();
  a.save_checkpoint(dir / "c");
  const int64_t saved_frames = a.frames();
  const IterationStats sa = a.iterate();

  HrlTrainer b(tiny_train_config());
  b.load_checkpoint(dir / "c");
  EXPECT_EQ(b.frames(), saved_frames);
  EXPECT_EQ(b.iterations(), 1);
  const IterationStats sb = b.iterate();
  EXPECT_EQ(sa.frames, sb.frames);
  EXPECT_EQ(sa.update.terms.loss, sb.update.terms.loss);
  EXPECT_EQ(params_of(a.policy()), params_of(b.policy()));
  EXPECT_EQ(a.rng().state(), b.rng().state());
}

TEST(HrlTrainer, RunWritesTheCsvLogAndResumes) {
  const fs::path dir = temp_dir("run");
  HrlTrainConfig c = tiny_train_config();
  c.out_dir = dir;
  c.frames = 150;
  c.eval_interval_frames = 100;
  int64_t frames_first = 0, iters_first = 0;
  {
    HrlTrainer t(c);
    EXPECT_FALSE(t.resume());
    t.run(nullptr, nullptr, false);
    frames_first = t.frames();
    iters_first = t.iterations();
    EXPECT_GE(frames_first, 150);
  }
  EXPECT_TRUE(fs::exists(dir / "policy.safetensors"));
  EXPECT_TRUE(fs::exists(dir / "checkpoints" / "latest"));
  c.frames = frames_first + 100;
  {
    HrlTrainer t(c);
    ASSERT_TRUE(t.resume());
    EXPECT_EQ(t.frames(), frames_first);
    EXPECT_EQ(t.iterations(), iters_first);
    t.run(nullptr, nullptr, false);
    EXPECT_GT(t.iterations(), iters_first);
  }
  std::ifstream f(dir / "eval.csv");
  std::string line;
  std::getline(f, line);
  EXPECT_EQ(line,
            "frames,return_mean,return_std,success_rate,policy_loss,value_loss,entropy,fps,"
            "train_return,train_success,eval_subgoals,eval_frames,capacity_hits_train,"
            "capacity_hits_eval");
  std::vector<int64_t> frames;
  while (std::getline(f, line)) {
    int commas = 0;
    for (char ch : line) commas += ch == ',';
    EXPECT_EQ(commas, 13) << line;
    frames.push_back(std::stoll(line.substr(0, line.find(','))));
  }
  ASSERT_GE(frames.size(), 3u);  // frame 0, after the first budget, after the resumed one
  EXPECT_EQ(frames.front(), 0);
  for (size_t i = 1; i < frames.size(); ++i) EXPECT_GT(frames[i], frames[i - 1]);
  // The policy file loads on its own.
  const auto p = model::FlamingoPolicy::from_checkpoint(dir / "policy.safetensors");
  EXPECT_EQ(p->config().d(), 32);
}

// A model that holds fewer images than an episode needs: an episode that would overflow is cut
// before the subgoal that would not fit, scored 0 and counted, in training and in evaluation,
// in the CSV and across a checkpoint, and the run warns.
TEST(HrlTrainer, EpisodesCutAtTheImageCapacityAreCounted) {
  const fs::path dir = temp_dir("capacity");
  HrlTrainConfig c = tiny_train_config();
  c.out_dir = dir;
  c.frames = 120;
  c.eval_interval_frames = 60;
  c.eval_episodes = 6;
  c.rollout.history_mode = HistoryMode::kFull;
  c.max_media = 1 + 16;  // o_0 and one subgoal's 16 steps: no second subgoal fits
  int64_t hits = 0;
  int eval_hits_at_start = 0;
  {
    HrlTrainer t(c);
    EXPECT_EQ(t.policy().config().resampler.num_media_embeds, 17);
    OracleSkillExecutor oracle;
    model::Arena arena;
    for (int i = 0; i < c.eval_episodes; ++i) {
      const HrlEpisode ep =
          collect_episode(t.policy(), t.tokenizer(), t.level(), c.eval_seed_base + i, t.actions(),
                          oracle, c.rollout, nullptr, arena);
      EXPECT_EQ(ep.num_subgoals(), 1);
      if (ep.truncated) {
        EXPECT_EQ(ep.raw_return, 0.0);
      }
      eval_hits_at_start += ep.truncated ? 1 : 0;
    }
    EXPECT_GT(eval_hits_at_start, 0);
    EXPECT_EQ(t.evaluate(c.eval_episodes).capacity_hits, eval_hits_at_start);
    t.run(nullptr, nullptr, false);
    hits = t.capacity_hits();
    EXPECT_GT(hits, 0);
    EXPECT_LE(hits, t.episodes());
    EXPECT_TRUE(t.capacity_warning());
    EXPECT_NE(t.capacity_summary().find("--max-media"), std::string::npos);
  }
  {
    HrlTrainer t(c);
    ASSERT_TRUE(t.resume());
    EXPECT_EQ(t.capacity_hits(), hits);
  }
  // The CSV's training column adds up to the run's count; its first row is the untrained
  // policy's evaluation.
  std::ifstream f(dir / "eval.csv");
  std::string line;
  std::getline(f, line);
  int rows = 0;
  int64_t train_hits = 0;
  while (std::getline(f, line)) {
    const size_t last = line.rfind(',');
    const size_t before = line.rfind(',', last - 1);
    const int eval_hits = std::stoi(line.substr(last + 1));
    if (rows == 0) {
      EXPECT_EQ(eval_hits, eval_hits_at_start) << line;
    }
    train_hits += std::stoll(line.substr(before + 1, last - before - 1));
    ++rows;
  }
  EXPECT_GE(rows, 2);
  EXPECT_EQ(train_hits, hits);
}

// The stability remedy reaches the update: the same seed and episodes give other parameters
// with standardised advantages, and the paper's setting is untouched by the option's presence.
TEST(HrlTrainer, NormalizedAdvantagesChangeTheUpdateOnlyWhenAsked) {
  HrlTrainConfig c = tiny_train_config(5);
  HrlTrainer paper(c), again(c);
  c.ppo.normalize_advantages = true;
  HrlTrainer remedy(c);
  paper.iterate();
  again.iterate();
  remedy.iterate();
  EXPECT_EQ(params_of(paper.policy()), params_of(again.policy()));
  EXPECT_NE(params_of(paper.policy()), params_of(remedy.policy()));
}

// An executor that never achieves its subgoal: every subgoal spends its whole budget, so an
// episode runs to the level's 128-step limit, the longest a full history can get.
class SpinningExecutor final : public SkillExecutor {
 public:
  std::string_view name() const override { return "spin"; }
  void begin_subgoal(const env::Subgoal&, const std::string&, bool) override {}
  env::Action act(const env::Env&, std::span<const uint8_t>, const env::SubgoalOracle&) override {
    return env::Action::Left;
  }
};

// The preset's capacity (129 images) holds the full history of a whole 128-step episode.
TEST(HrlTrainer, TheDefaultCapacityHoldsTheLongestFullHistory) {
  HrlTrainConfig c = tiny_train_config(3);
  c.customize_model = [](model::FlamingoConfig& m) {
    testing::make_tiny(m);
    m.resampler.num_media_embeds = model::FlamingoConfig::small().resampler.num_media_embeds;
  };
  HrlTrainer t(c);
  ASSERT_EQ(t.policy().config().resampler.num_media_embeds, 129);
  RolloutConfig rc;
  rc.history_mode = HistoryMode::kFull;
  SpinningExecutor spin;
  AgentRng rng(5);
  model::Arena arena;
  const HrlEpisode ep =
      collect_episode(t.policy(), t.tokenizer(), t.level(), 11, t.actions(), spin, rc, &rng, arena);
  EXPECT_FALSE(ep.truncated);
  EXPECT_EQ(ep.frames, 128);
  EXPECT_EQ(ep.num_subgoals(), 8);
  EXPECT_EQ(ep.history.media.size(), 129u);
  // One image fewer and the last subgoal no longer fits: the episode is cut and says so.
  HrlTrainConfig c128 = c;
  c128.max_media = 128;
  HrlTrainer t128(c128);
  const HrlEpisode cut = collect_episode(t128.policy(), t128.tokenizer(), t128.level(), 11,
                                         t128.actions(), spin, rc, &rng, arena);
  EXPECT_TRUE(cut.truncated);
  EXPECT_EQ(cut.num_subgoals(), 7);
  EXPECT_EQ(cut.raw_return, 0.0);
}

}  // namespace
}  // namespace vlmhrl::agent
