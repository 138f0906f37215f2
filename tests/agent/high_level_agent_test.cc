// The serving API: the stateless proposal equals the incremental per-episode cache, answers
// are deterministic for a seed and safe to compute from several threads, and malformed
// histories are refused.
#include "vlmhrl/agent/high_level_agent.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <thread>
#include <vector>

#include "tiny_model.h"
#include "vlmhrl/agent/capacity.h"
#include "vlmhrl/agent/rollout.h"
#include "vlmhrl/env/levels.h"

namespace vlmhrl::agent {
namespace {

std::shared_ptr<const model::BpeTokenizer> tokenizer() {
  static const auto tok =
      std::make_shared<const model::BpeTokenizer>(model::BpeTokenizer::from_default_dir());
  return tok;
}

std::vector<std::string> texts(const env::Level& level) {
  std::vector<std::string> t;
  for (const auto& sg : level.subgoals()) t.push_back(sg.text);
  return t;
}

// An episode played with oracle skills and a fixed subgoal schedule, as a client would report.
EpisodeRecord play(const env::Level& level, uint64_t seed, const std::vector<int>& schedule) {
  env::Env e;
  level.reset(e, seed);
  EpisodeRecord v;
  v.goal = e.mission();
  v.initial_observation.resize(kObservationBytes);
  e.observe(v.initial_observation.data());
  OracleSkillExecutor oracle;
  int prev = -1;
  for (int id : schedule) {
    const auto& sg = level.subgoals()[static_cast<size_t>(id)];
    SubgoalRun r = run_subgoal(e, sg, prev, oracle, 16);
    prev = id;
    v.subgoals.push_back({r.text, std::move(r.observations), r.outcome});
    if (r.episode_done) break;
  }
  return v;
}

struct Fixture {
  std::unique_ptr<env::Level> level = env::make_level("DiscoverHiddenBallBlueBoxR2");
  std::shared_ptr<const model::FlamingoPolicy> policy =
      std::make_shared<const model::FlamingoPolicy>(testing::tiny_config(), 5);
  HighLevelAgent agent{policy, tokenizer(), texts(*level)};
};

TEST(HighLevelAgent, StatelessAndCachedAnswersAgree) {
  Fixture f;
  const EpisodeRecord full = play(*f.level, 9, {1, 2, 1, 0, 2, 1});
  for (HistoryMode mode : {HistoryMode::kAbstract, HistoryMode::kFull}) {
    EpisodeCache cache(f.agent, mode);
    model::Arena scratch;
    for (size_t n = 0; n <= full.subgoals.size(); ++n) {
      EpisodeRecord v = full;
      v.subgoals.resize(n);
      const ProposalResult a = f.agent.propose(v, mode, false, 1000 + n);
      const ProposalResult b = cache.propose(v, false, 1000 + n, scratch);
      EXPECT_EQ(a.subgoal_id, b.subgoal_id) << "after " << n << " subgoals";
      ASSERT_EQ(a.probs.size(), 3u);
      for (size_t i = 0; i < a.probs.size(); ++i) EXPECT_NEAR(a.probs[i], b.probs[i], 1e-5);
      EXPECT_NEAR(a.value, b.value, 1e-4);
      EXPECT_NEAR(a.log_prob, b.log_prob, 1e-4);
      EXPECT_EQ(b.cache_hit, n > 0);
      float sum = 0;
      for (float p : a.probs) sum += p;
      EXPECT_NEAR(sum, 1.0f, 1e-5);
    }
    EXPECT_EQ(cache.cached_subgoals(), static_cast<int>(full.subgoals.size()));
  }
}

// The trainer's rollout and the server's incremental path read an episode alike: replaying a
// collected episode's history through EpisodeCache, one subgoal at a time, gives the
// rollout's own choices, log-probabilities and values.
TEST(HighLevelAgent, ServedProposalsEqualTheTrainingRollout) {
  Fixture f;
  model::FlamingoPolicy policy(testing::tiny_config(), 5);  // the same weights as f.policy
  const ActionSpace& actions = f.agent.actions();
  for (HistoryMode mode : {HistoryMode::kAbstract, HistoryMode::kFull}) {
    RolloutConfig rc;
    rc.history_mode = mode;
    OracleSkillExecutor oracle;
    model::Arena arena;
    const HrlEpisode ep =
        collect_episode(policy, *tokenizer(), *f.level, 21, actions, oracle, rc, nullptr, arena);
    ASSERT_GE(ep.num_subgoals(), 2);
    // The history as a client would send it, from the rollout's images in attachment order.
    auto image = [&](size_t i) {
      return std::vector<uint8_t>(
          ep.images.begin() + static_cast<long>(i * kObservationBytes),
          ep.images.begin() + static_cast<long>((i + 1) * kObservationBytes));
    };
    EpisodeRecord view;
    view.goal = ep.goal;
    view.initial_observation = image(0);
    size_t next = 1;
    EpisodeCache cache(f.agent, mode);
    model::Arena scratch;
    for (int k = 0; k < ep.num_subgoals(); ++k) {
      const ProposalResult r = cache.propose(view, true, 0, scratch);
      EXPECT_EQ(r.subgoal_id, ep.subgoals[static_cast<size_t>(k)]) << "subgoal " << k;
      EXPECT_NEAR(r.log_prob, ep.logp_old[static_cast<size_t>(k)], 1e-5) << "subgoal " << k;
      EXPECT_NEAR(r.value, ep.value_old[static_cast<size_t>(k)], 1e-5) << "subgoal " << k;
      FinishedSubgoal s;
      s.text = f.level->subgoals()[static_cast<size_t>(ep.subgoals[static_cast<size_t>(k)])].text;
      s.outcome = ep.outcomes[static_cast<size_t>(k)];
      const int n = mode == HistoryMode::kFull ? ep.steps[static_cast<size_t>(k)] : 2;
      for (int i = 0; i < n; ++i) {
        const auto o = image(next++);
        s.observations.insert(s.observations.end(), o.begin(), o.end());
      }
      view.subgoals.push_back(std::move(s));
    }
    EXPECT_EQ(next * kObservationBytes, ep.images.size());
  }
}

// The incremental episode counts what the model can still take, and a history beyond it is
// refused with the typed answer every time it is asked, not once: the refused subgoals stay
// due, they are not taken as decided.
TEST(IncrementalEpisode, CountsTheRoomLeftAndRefusesABeyondCapacityHistoryEveryTime) {
  Fixture f;
  model::FlamingoConfig c = testing::tiny_config();
  // A history of three one-step subgoals that failed (the view of the first observation each).
  EpisodeRecord full = play(*f.level, 9, {});
  for (int k = 0; k < 3; ++k)
    full.subgoals.push_back(
        {texts(*f.level)[0], full.initial_observation, SubgoalOutcome::kFailure});
  c.resampler.num_media_embeds = 5;  // the prefix's image and two abstract subgoals' pairs
  const auto small = std::make_shared<const model::FlamingoPolicy>(c, 5);
  IncrementalEpisode ep(*small, *tokenizer(), HistoryMode::kAbstract, HistoryStyle::kAuthor);
  ep.start(full.goal, full.initial_observation.data());
  EXPECT_EQ(ep.room().images, 4);
  EXPECT_EQ(ep.room().tokens, c.lm.n_positions - static_cast<int64_t>(ep.history().ids.size()));
  model::Arena arena;
  EXPECT_TRUE(ep.pending());
  ep.decide({}, arena);
  EXPECT_FALSE(ep.pending());
  ep.add(full.subgoals[0]);
  ep.add(full.subgoals[1]);
  EXPECT_EQ(ep.room().images, 0);
  ep.decide({}, arena);
  ep.add(full.subgoals[2]);
  EXPECT_EQ(ep.room().images, -2);
  for (int attempt = 0; attempt < 2; ++attempt) {
    EXPECT_THROW(ep.decide({}, arena), CapacityExceeded);
    EXPECT_TRUE(ep.pending());
  }
  HighLevelAgent agent(small, tokenizer(), texts(*f.level));
  EpisodeCache cache(agent, HistoryMode::kAbstract);
  EpisodeRecord two = full;
  two.subgoals.resize(2);
  cache.propose(two, true, 1, arena);  // fits: the cache holds a decision
  for (int attempt = 0; attempt < 2; ++attempt)
    EXPECT_THROW(cache.propose(full, true, 1, arena), CapacityExceeded) << "attempt " << attempt;
}

TEST(HighLevelAgent, CacheRebuildsWhenTheHistoryDoesNotExtendIt) {
  Fixture f;
  EpisodeCache cache(f.agent, HistoryMode::kAbstract);
  model::Arena scratch;
  const EpisodeRecord a = play(*f.level, 9, {1, 2});
  const EpisodeRecord b = play(*f.level, 10, {0});
  cache.propose(a, true, 1, scratch);
  const ProposalResult rb = cache.propose(b, true, 1, scratch);
  EXPECT_FALSE(rb.cache_hit);
  const ProposalResult sb = f.agent.propose(b, HistoryMode::kAbstract, true, 1);
  EXPECT_EQ(rb.subgoal_id, sb.subgoal_id);
  EXPECT_NEAR(rb.value, sb.value, 1e-4);
  // A changed earlier record (another status) is not a continuation either.
  EpisodeRecord b2 = b;
  b2.subgoals[0].outcome = SubgoalOutcome::kFailure;
  EXPECT_FALSE(cache.propose(b2, true, 1, scratch).cache_hit);
}

TEST(HighLevelAgent, DeterministicForASeedAndThreadSafe) {
  Fixture f;
  const EpisodeRecord v = play(*f.level, 12, {2, 0});
  std::vector<ProposalResult> ref;
  for (uint64_t s = 0; s < 16; ++s) ref.push_back(f.agent.propose(v, HistoryMode::kFull, false, s));
  int distinct = 0;
  for (const auto& r : ref) distinct |= 1 << r.subgoal_id;
  EXPECT_GT(__builtin_popcount(distinct), 1);  // sampling does depend on the seed
  std::vector<std::vector<ProposalResult>> got(4);
  std::vector<std::thread> threads;
  for (int t = 0; t < 4; ++t)
    threads.emplace_back([&, t] {
      for (uint64_t s = 0; s < 16; ++s)
        got[t].push_back(f.agent.propose(v, HistoryMode::kFull, false, s));
    });
  for (auto& th : threads) th.join();
  for (int t = 0; t < 4; ++t)
    for (uint64_t s = 0; s < 16; ++s) {
      EXPECT_EQ(got[t][s].subgoal_id, ref[s].subgoal_id);
      EXPECT_EQ(got[t][s].probs, ref[s].probs);
      EXPECT_EQ(got[t][s].value, ref[s].value);
    }
  const ProposalResult g = f.agent.propose(v, HistoryMode::kFull, true, 99);
  EXPECT_EQ(g.subgoal_id, std::max_element(g.probs.begin(), g.probs.end()) - g.probs.begin());
}

TEST(HighLevelAgent, RefusesMalformedHistories) {
  Fixture f;
  EpisodeRecord v = play(*f.level, 3, {0});
  EpisodeRecord bad = v;
  bad.initial_observation.resize(100);
  EXPECT_THROW(f.agent.propose(bad, HistoryMode::kFull, true, 1), std::invalid_argument);
  bad = v;
  bad.subgoals[0].observations.clear();
  EXPECT_THROW(f.agent.propose(bad, HistoryMode::kFull, true, 1), std::invalid_argument);
  EXPECT_THROW(HighLevelAgent(f.policy, tokenizer(), {"fly to the moon"}), std::invalid_argument);
}

TEST(ActionSpace, MapsTaskSubgoalsOntoTheFullVocabulary) {
  const ActionSpace a({"open the blue box", "pick up the green ball", "pick up the red ball"}, 84);
  EXPECT_EQ(a.action(0), 12);          // OpenBox block starts at 12, blue first
  EXPECT_EQ(a.action(1), 18 + 6 + 1);  // Pickup: boxes, then balls; green is colour 1
  EXPECT_EQ(a.action(2), 18 + 6 + 4);
  int allowed = 0;
  for (uint8_t m : a.mask()) allowed += m != 0;
  EXPECT_EQ(allowed, 3);
  const ActionSpace same({"x", "y"}, 2);
  EXPECT_TRUE(same.mask().empty());
  EXPECT_EQ(same.action(1), 1);
}

}  // namespace
}  // namespace vlmhrl::agent
