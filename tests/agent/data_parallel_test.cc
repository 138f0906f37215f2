// Data-parallel training with threads standing in for processes
// (tests/support/thread_communicator.h): two ranks collect the same episodes as one process,
// end every iteration with the same state on both ranks, and stay within float rounding of
// the one-process run; diverged ranks stop the run; batch-statistics BatchNorm is refused;
// episodes cross between processes intact.
#include <gtest/gtest.h>

#include <cmath>
#include <memory>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "../support/thread_communicator.h"
#include "tiny_model.h"
#include "vlmhrl/agent/episode_transfer.h"
#include "vlmhrl/agent/trainer.h"

namespace vlmhrl::agent {
namespace {

HrlTrainConfig config() {
  HrlTrainConfig c;
  c.level = "DiscoverHiddenBallBlueBoxR2";
  c.seed = 5;
  c.episodes_per_iteration = 5;  // uneven: rank 0 collects 3, rank 1 collects 2
  c.ppo.minibatch_episodes = 2;
  c.ppo.epochs = 2;
  c.lr = 1e-3f;
  c.customize_model = [](model::FlamingoConfig& m) { testing::make_tiny(m); };
  return c;
}

struct RankResult {
  std::vector<IterationStats> iterations;
  EvalStats eval;
  std::vector<float> params;
  uint64_t checksum = 0;
  std::string error;
};

// Runs `body` on P ranks, each on its own thread with its own trainer.
template <class Body>
std::vector<RankResult> on_ranks(int P, HrlTrainConfig c, Body body) {
  auto group = std::make_shared<vlmhrl::testing::ThreadGroup>(P);
  std::vector<RankResult> out(static_cast<size_t>(P));
  std::vector<std::thread> threads;
  for (int r = 0; r < P; ++r)
    threads.emplace_back([&, r] {
      HrlTrainConfig cr = c;
      cr.comm = std::make_shared<vlmhrl::testing::ThreadCommunicator>(group, r);
      try {
        HrlTrainer t(cr);
        body(t, out[static_cast<size_t>(r)], r);
        out[static_cast<size_t>(r)].checksum = t.state_checksum();
      } catch (const std::exception& e) {
        out[static_cast<size_t>(r)].error = e.what();
      }
    });
  for (auto& t : threads) t.join();
  return out;
}

void train(HrlTrainer& t, RankResult& r, int /*rank*/) {
  for (int i = 0; i < 3; ++i) r.iterations.push_back(t.iterate());
  r.eval = t.evaluate(5);
  model::ParamStore& ps = t.policy().params();
  r.params.assign(ps.data(), ps.data() + ps.size());
}

TEST(DataParallel, TwoProcessesTrainLikeOne) {
  std::vector<RankResult> one = on_ranks(1, config(), train);
  std::vector<RankResult> two = on_ranks(2, config(), train);
  ASSERT_EQ(one[0].error, "");
  ASSERT_EQ(two[0].error, "");
  ASSERT_EQ(two[1].error, "");
  EXPECT_EQ(two[0].checksum, two[1].checksum) << "the ranks' training states differ";
  EXPECT_EQ(two[0].params, two[1].params);
  for (const RankResult& r : two) {
    ASSERT_EQ(r.iterations.size(), 3u);
    for (size_t i = 0; i < 3; ++i) {
      const IterationStats &a = one[0].iterations[i], &b = r.iterations[i];
      // The same episodes: the union of the ranks' equals the one process's.
      EXPECT_EQ(a.frames, b.frames) << "iteration " << i;
      EXPECT_EQ(a.episodes, b.episodes);
      EXPECT_DOUBLE_EQ(a.train_return_mean, b.train_return_mean);
      EXPECT_DOUBLE_EQ(a.train_success_rate, b.train_success_rate);
      EXPECT_DOUBLE_EQ(a.subgoals_mean, b.subgoals_mean);
      // The same updates up to the order of the gradient additions.
      EXPECT_EQ(a.update.minibatches, b.update.minibatches);
      EXPECT_NEAR(a.update.terms.loss, b.update.terms.loss, 1e-5);
      EXPECT_NEAR(a.update.terms.entropy, b.update.terms.entropy, 1e-5);
      EXPECT_NEAR(a.update.grad_norm, b.update.grad_norm, 1e-4 * (1.0 + a.update.grad_norm));
    }
    EXPECT_DOUBLE_EQ(one[0].eval.return_mean, r.eval.return_mean);
    EXPECT_DOUBLE_EQ(one[0].eval.success_rate, r.eval.success_rate);
    EXPECT_DOUBLE_EQ(one[0].eval.frames_mean, r.eval.frames_mean);
  }
  ASSERT_EQ(one[0].params.size(), two[0].params.size());
  double worst = 0.0;
  for (size_t i = 0; i < one[0].params.size(); ++i)
    worst = std::max(worst, static_cast<double>(std::fabs(one[0].params[i] - two[0].params[i])));
  EXPECT_LT(worst, 1e-5) << "parameters after 3 iterations, 1 vs 2 processes";
}

TEST(DataParallel, DivergedProcessesStopTheRun) {
  HrlTrainConfig c = config();
  c.frames = 1;  // one iteration, then the final checkpoint compares the ranks
  c.eval_episodes = 2;
  std::vector<RankResult> two = on_ranks(2, c, [](HrlTrainer& t, RankResult&, int rank) {
    if (rank == 1) t.policy().params().data()[0] += 1.0f;
    t.run(nullptr, nullptr, false);
  });
  for (const RankResult& r : two) {
    EXPECT_NE(r.error.find("diverged"), std::string::npos) << r.error;
    EXPECT_NE(r.error.find("process 1"), std::string::npos) << r.error;
  }
}

TEST(DataParallel, BatchStatisticsBatchNormIsRefused) {
  HrlTrainConfig c = config();
  c.bn_mode = model::BnMode::kBatchStats;
  std::vector<RankResult> two = on_ranks(2, c, [](HrlTrainer&, RankResult&, int) {});
  for (const RankResult& r : two) EXPECT_NE(r.error.find("--bn running"), std::string::npos);
}

TEST(EpisodeTransfer, RoundTripsTheUpdateFieldsAndRejectsBadBytes) {
  HrlEpisode ep;
  ep.history.ids = {5, 6, 7, 8, 9};
  ep.history.media_locations = {0, 1, 0, 1, 0};
  ep.history.media.resize(2);
  ep.history.decision_positions = {2, 4};
  ep.images.assign(2 * 147, 3);
  ep.actions = {1, 4};
  ep.subgoals = {1, 4};
  ep.logp_old = {-0.5f, -1.25f};
  ep.value_old = {0.25f, 2.0f};
  ep.advantages = {1.5f, -0.75f};
  ep.returns = {1.75f, 1.25f};
  std::vector<uint8_t> bytes;
  append_update_fields(ep, bytes);
  append_update_fields(ep, bytes);
  size_t at = 0;
  for (int copy = 0; copy < 2; ++copy) {
    const HrlEpisode back = read_update_fields(bytes, at);
    EXPECT_EQ(back.history.ids, ep.history.ids);
    EXPECT_EQ(back.history.media_locations, ep.history.media_locations);
    EXPECT_EQ(back.history.media.size(), 2u);
    EXPECT_EQ(back.history.decision_positions, ep.history.decision_positions);
    EXPECT_EQ(back.images, ep.images);
    EXPECT_EQ(back.actions, ep.actions);
    EXPECT_EQ(back.num_subgoals(), 2);
    EXPECT_EQ(back.logp_old, ep.logp_old);
    EXPECT_EQ(back.value_old, ep.value_old);
    EXPECT_EQ(back.advantages, ep.advantages);
    EXPECT_EQ(back.returns, ep.returns);
  }
  EXPECT_EQ(at, bytes.size());
  for (size_t cut : {size_t{3}, bytes.size() / 4, bytes.size() / 2 - 1}) {
    size_t from = 0;
    EXPECT_THROW(read_update_fields(std::span<const uint8_t>(bytes).first(cut), from),
                 std::runtime_error)
        << cut;
  }
  HrlEpisode bad = ep;
  bad.returns.pop_back();
  std::vector<uint8_t> b2;
  append_update_fields(bad, b2);
  size_t from = 0;
  EXPECT_THROW(read_update_fields(b2, from), std::runtime_error);
}

}  // namespace
}  // namespace vlmhrl::agent
