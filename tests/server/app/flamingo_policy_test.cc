// The Flamingo SubgoalPolicy adapter: answers with the per-episode cache equal the stateless
// answers, the cache is bounded and expires, unreadable queries are rejected one by one, and
// the policy passes the PolicyTable's probe on every default task.
#include <gtest/gtest.h>

#include <cmath>
#include <thread>

#include "../test_support.h"
#include "vlmhrl/agent/observation_images.h"
#include "vlmhrl/agent/skill_executor.h"
#include "vlmhrl/agent/trainer.h"
#include "vlmhrl/env/levels.h"
#include "vlmhrl/server/policy_table.h"
#include "vlmhrl/server/task_registry.h"
#include "vlmhrl/server_app/flamingo_policy.h"
#include "vlmhrl/server_app/level_tasks.h"

namespace vlmhrl::server_app {
namespace {

using server::EpisodeHistory;
using server::ProposalQuery;

std::shared_ptr<const model::FlamingoPolicy> shared_model() {
  static const auto m = make_untrained_flamingo("small", 7);
  return m;
}
std::shared_ptr<const model::BpeTokenizer> shared_tokenizer() {
  static const auto t = load_tokenizer("");
  return t;
}

std::shared_ptr<const server::TaskSpec> task(const std::string& name) {
  for (const server::TaskSpec& t : level_tasks()) {
    if (t.name == name) return std::make_shared<const server::TaskSpec>(t);
  }
  return nullptr;
}

server::Observation obs(const uint8_t* bytes) {
  server::Observation o;
  std::copy(bytes, bytes + server::kSymbolicBytes, o.grid.begin());
  return o;
}

// A real episode of the level: oracle skills run the subgoals in a seeded order.
EpisodeHistory simulate(const std::string& level_name, uint64_t seed, int max_subgoals) {
  auto level = env::make_level(level_name);
  env::Env e;
  level->reset(e, seed);
  EpisodeHistory h;
  h.goal = e.mission();
  uint8_t o0[147];
  e.observe(o0);
  h.initial_observation = obs(o0);
  agent::OracleSkillExecutor oracle;
  int previous = -1;
  const auto& set = level->subgoals();
  for (int k = 0; k < max_subgoals; ++k) {
    const env::Subgoal& sg = set[static_cast<size_t>((seed + 3 * k) % set.size())];
    agent::SubgoalRun run = agent::run_subgoal(e, sg, previous, oracle, 16);
    previous = sg.id;
    server::SubgoalRecord r;
    r.subgoal_seq = static_cast<uint32_t>(k);
    r.subgoal_id = static_cast<uint32_t>(sg.id);
    r.subgoal_text = run.text;
    r.status = run.outcome == agent::SubgoalOutcome::kSuccess ? server::SubgoalStatus::kSuccess
               : run.outcome == agent::SubgoalOutcome::kFailure
                   ? server::SubgoalStatus::kFailure
                   : server::SubgoalStatus::kInProgress;
    for (int s = 0; s < run.steps; ++s) r.observations.push_back(obs(&run.observations[s * 147]));
    h.subgoals.push_back(std::move(r));
    if (run.episode_done) break;
  }
  return h;
}

ProposalQuery query(const std::string& task_name, EpisodeHistory h, const std::string& episode,
                    bool greedy, uint64_t seed,
                    server::HistoryMode mode = server::HistoryMode::kAbstract) {
  ProposalQuery q;
  q.task = task(task_name);
  q.history = std::move(h);
  q.history_mode = mode;
  q.greedy = greedy;
  q.seed = seed;
  q.episode_key = episode;
  return q;
}

EpisodeHistory prefix(const EpisodeHistory& h, size_t n) {
  EpisodeHistory p = h;
  p.subgoals.resize(n);
  return p;
}

void expect_same(const server::Proposal& a, const server::Proposal& b, const std::string& where) {
  ASSERT_TRUE(a.rejected.empty()) << where << ": " << a.rejected;
  ASSERT_TRUE(b.rejected.empty()) << where << ": " << b.rejected;
  EXPECT_EQ(a.subgoal_id, b.subgoal_id) << where;
  EXPECT_EQ(a.text, b.text) << where;
  EXPECT_EQ(a.skill, b.skill) << where;
  ASSERT_EQ(a.probs.size(), b.probs.size()) << where;
  for (size_t i = 0; i < a.probs.size(); ++i) EXPECT_NEAR(a.probs[i], b.probs[i], 1e-5) << where;
  EXPECT_NEAR(a.value, b.value, 1e-4) << where;
  EXPECT_NEAR(a.log_prob, b.log_prob, 1e-4) << where;
  EXPECT_EQ(a.policy_version, b.policy_version) << where;
}

TEST(FlamingoPolicy, CachedAnswersEqualStatelessAnswers) {
  EpisodeCacheOptions on;
  on.max_episodes = 8;
  EpisodeCacheOptions off;
  off.max_bytes = 0;
  FlamingoSubgoalPolicy cached(shared_model(), shared_tokenizer(), 5, "small", "test", on);
  FlamingoSubgoalPolicy plain(shared_model(), shared_tokenizer(), 5, "small", "test", off);
  int hits = 0, checked = 0;
  for (const std::string level : {"DiscoverHiddenBallBlueBoxR2", "MoveToNeighborClosedRoomR2"}) {
    for (const auto mode : {server::HistoryMode::kAbstract, server::HistoryMode::kFull}) {
      EpisodeHistory h;
      for (uint64_t seed = 11; seed < 60 && h.subgoals.size() < 3; ++seed) {
        h = simulate(level, seed, 4);
      }
      ASSERT_GE(h.subgoals.size(), 3U);
      for (size_t n = 0; n <= h.subgoals.size(); ++n) {
        for (const bool greedy : {true, false}) {
          const std::string where = level + " n=" + std::to_string(n) + (greedy ? " greedy" : "");
          const auto a = cached.propose_batch(
              {query(level, prefix(h, n), "ep-" + level, greedy, 100 + n, mode)})[0];
          const auto b = plain.propose_batch(
              {query(level, prefix(h, n), "ep-" + level, greedy, 100 + n, mode)})[0];
          expect_same(a, b, where);
          EXPECT_FALSE(b.cache_hit);
          hits += a.cache_hit ? 1 : 0;
          ++checked;
        }
      }
    }
  }
  // Every call after the first of each (episode, mode) extends the cached state.
  EXPECT_EQ(hits, checked - 4);
  EXPECT_EQ(plain.cache_stats().entries, 0U);
  EXPECT_GT(plain.cache_stats().bypassed, 0U);
}

// A policy trained on pixels serves histories of RGB images at its size (the wire's
// EncodedImage, decoded): cached answers equal stateless ones, GetServerInfo says what it
// reads, and symbolic views or images of another size are refused naming what it reads.
server::Observation image_of(const server::Observation& symbolic,
                             const agent::ObservationImages& im, int side) {
  server::Observation o;
  o.kind = server::Observation::Kind::kImage;
  o.image.width = o.image.height = side;
  o.image.rgb = im.of(symbolic.grid);
  return o;
}

EpisodeHistory as_images(const EpisodeHistory& h, const agent::ObservationImages& im, int side) {
  EpisodeHistory out = h;
  out.initial_observation = image_of(h.initial_observation, im, side);
  for (server::SubgoalRecord& r : out.subgoals)
    for (server::Observation& o : r.observations) o = image_of(o, im, side);
  return out;
}

TEST(FlamingoPolicy, AnRgbPolicyServesImagesOfItsSize) {
  agent::HrlTrainConfig c;
  c.observations = agent::VisionInput::kRgb;
  c.rgb_size = 56;
  const std::shared_ptr<const model::FlamingoPolicy> rgb(
      model::FlamingoPolicy::create(agent::hrl_model_config(c), "", 7));
  const agent::ObservationImages im(rgb->config());
  EpisodeCacheOptions on;
  on.max_episodes = 4;
  EpisodeCacheOptions off;
  off.max_bytes = 0;
  FlamingoSubgoalPolicy cached(rgb, shared_tokenizer(), 2, "small", "test", on);
  FlamingoSubgoalPolicy plain(rgb, shared_tokenizer(), 2, "small", "test", off);
  const server::ObservationSpec spec = cached.observations();
  EXPECT_FALSE(spec.symbolic);
  EXPECT_TRUE(spec.images);
  EXPECT_EQ(spec.image_width, 56u);
  EXPECT_EQ(spec.image_height, 56u);
  const std::string level = "DiscoverHiddenBallBlueBoxR2";
  EpisodeHistory h;
  for (uint64_t seed = 11; seed < 60 && h.subgoals.size() < 3; ++seed) h = simulate(level, seed, 4);
  ASSERT_GE(h.subgoals.size(), 3U);
  const EpisodeHistory pixels = as_images(h, im, 56);
  int hits = 0;
  for (size_t n = 0; n <= pixels.subgoals.size(); ++n) {
    const auto a = cached.propose_batch({query(level, prefix(pixels, n), "rgb", true, 1)})[0];
    const auto b = plain.propose_batch({query(level, prefix(pixels, n), "rgb", true, 1)})[0];
    expect_same(a, b, "n=" + std::to_string(n));
    hits += a.cache_hit ? 1 : 0;
  }
  EXPECT_EQ(hits, static_cast<int>(pixels.subgoals.size()));
  const auto symbolic = cached.propose_batch({query(level, h, "", true, 1)})[0];
  EXPECT_NE(symbolic.rejected.find("56x56 RGB images"), std::string::npos) << symbolic.rejected;
  EpisodeHistory small = pixels;
  small.subgoals[1].observations.back().image.width = 28;
  small.subgoals[1].observations.back().image.height = 28;
  small.subgoals[1].observations.back().image.rgb.resize(28 * 28 * 3);
  const auto wrong = cached.propose_batch({query(level, small, "", true, 1)})[0];
  EXPECT_NE(wrong.rejected.find("an image of 28x28"), std::string::npos) << wrong.rejected;
  // The symbolic policy refuses the images, naming what it reads.
  FlamingoSubgoalPolicy grid(shared_model(), shared_tokenizer(), 1, "small", "test", on);
  const auto refused = grid.propose_batch({query(level, pixels, "", true, 1)})[0];
  EXPECT_NE(refused.rejected.find("symbolic observations"), std::string::npos) << refused.rejected;
}

// An abstract history reads each subgoal's first and last observation only: a client that
// sends just those two gets the answers of one that sends every step.
TEST(FlamingoPolicy, AbstractHistoriesNeedOnlyFirstAndLastObservations) {
  FlamingoSubgoalPolicy p(shared_model(), shared_tokenizer(), 3, "small", "test");
  const std::string level = "DiscoverHiddenBallBlueBoxR2";
  const EpisodeHistory full = simulate(level, 4, 5);
  EpisodeHistory ends = full;
  for (auto& r : ends.subgoals) {
    if (r.observations.size() > 2) r.observations = {r.observations.front(), r.observations.back()};
  }
  for (size_t n = 0; n <= full.subgoals.size(); ++n) {
    const auto a = p.propose_batch({query(level, prefix(full, n), "every-step", true, 1)}).at(0);
    const auto b = p.propose_batch({query(level, prefix(ends, n), "two-each", true, 1)}).at(0);
    expect_same(a, b, "after " + std::to_string(n) + " subgoals");
  }
}

TEST(FlamingoPolicy, HistoryThatDoesNotExtendTheCacheIsRebuilt) {
  FlamingoSubgoalPolicy cached(shared_model(), shared_tokenizer(), 1, "small", "test");
  FlamingoSubgoalPolicy plain(shared_model(), shared_tokenizer(), 1, "small", "test",
                              EpisodeCacheOptions{0, 0, std::chrono::seconds(1)});
  const std::string level = "DiscoverHiddenBallBlueBoxR2";
  EpisodeHistory h1;
  for (uint64_t seed = 3; seed < 60 && h1.subgoals.size() < 3; ++seed)
    h1 = simulate(level, seed, 4);
  const EpisodeHistory h2 = simulate(level, 4, 4);  // another episode under the same id
  ASSERT_GE(h1.subgoals.size(), 3U);
  cached.propose_batch({query(level, prefix(h1, 3), "same-id", true, 1)});
  // Shorter, then a different episode: both must be recomputed, not served stale.
  const auto shorter = cached.propose_batch({query(level, prefix(h1, 1), "same-id", true, 1)})[0];
  EXPECT_FALSE(shorter.cache_hit);
  expect_same(shorter, plain.propose_batch({query(level, prefix(h1, 1), "x", true, 1)})[0],
              "shorter");
  const auto other = cached.propose_batch({query(level, h2, "same-id", false, 9)})[0];
  EXPECT_FALSE(other.cache_hit);
  expect_same(other, plain.propose_batch({query(level, h2, "x", false, 9)})[0], "other episode");
  // A changed record (status flipped) in the middle also forces a rebuild.
  EpisodeHistory changed = h2;
  changed.subgoals[0].status = changed.subgoals[0].status == server::SubgoalStatus::kSuccess
                                   ? server::SubgoalStatus::kFailure
                                   : server::SubgoalStatus::kSuccess;
  const auto c = cached.propose_batch({query(level, changed, "same-id", false, 9)})[0];
  EXPECT_FALSE(c.cache_hit);
  expect_same(c, plain.propose_batch({query(level, changed, "x", false, 9)})[0], "changed");
}

TEST(FlamingoPolicy, CacheIsBoundedAndExpires) {
  EpisodeCacheOptions small_cache;
  small_cache.max_episodes = 2;
  small_cache.idle_timeout = std::chrono::hours(1);
  FlamingoSubgoalPolicy p(shared_model(), shared_tokenizer(), 1, "small", "test", small_cache);
  const std::string level = "DiscoverHiddenBallBlueBoxR2";
  for (int e = 0; e < 5; ++e) {
    p.propose_batch({query(level, simulate(level, 20 + e, 1), "ep" + std::to_string(e), true, 1)});
  }
  CacheStats s = p.cache_stats();
  EXPECT_EQ(s.entries, 2U);
  EXPECT_EQ(s.evicted, 3U);

  EpisodeCacheOptions expiring;
  expiring.max_episodes = 16;
  expiring.idle_timeout = std::chrono::milliseconds(20);
  FlamingoSubgoalPolicy q(shared_model(), shared_tokenizer(), 1, "small", "test", expiring);
  q.propose_batch({query(level, simulate(level, 1, 1), "old", true, 1)});
  std::this_thread::sleep_for(std::chrono::milliseconds(60));
  q.propose_batch({query(level, simulate(level, 2, 1), "new", true, 1)});
  s = q.cache_stats();
  EXPECT_EQ(s.expired, 1U);
  EXPECT_EQ(s.entries, 1U);
}

// An abstract history of `n` subgoals: the subgoals of a real episode, repeated.
EpisodeHistory long_history(const std::string& level, size_t n) {
  EpisodeHistory h = simulate(level, 31, 4);
  const std::vector<server::SubgoalRecord> base = h.subgoals;
  h.subgoals.clear();
  for (size_t k = 0; k < n; ++k) {
    h.subgoals.push_back(base[k % base.size()]);
    h.subgoals.back().subgoal_seq = static_cast<uint32_t>(k);
    h.subgoals.back().status = server::SubgoalStatus::kFailure;  // the episode goes on
  }
  return h;
}

TEST(FlamingoPolicy, CacheIsBudgetedInBytes) {
  const std::string level = "DiscoverHiddenBallBlueBoxR2";
  // What one episode of 16 subgoals holds, walked as an agent walks it.
  FlamingoSubgoalPolicy one(shared_model(), shared_tokenizer(), 1, "small", "test");
  const EpisodeHistory h16 = long_history(level, 16);
  for (size_t n = 0; n <= h16.subgoals.size(); ++n) {
    one.propose_batch({query(level, prefix(h16, n), "long", true, 1)});
  }
  const CacheStats alone = one.cache_stats();
  ASSERT_EQ(alone.entries, 1U);
  ASSERT_GT(alone.bytes, 0U);
  EXPECT_LE(256 * alone.bytes, EpisodeCacheOptions{}.max_bytes)
      << "the default budget holds 256 such episodes; one holds " << alone.bytes << " bytes";

  // A budget of two and a half such episodes keeps at most two, evicting the oldest.
  EpisodeCacheOptions tight;
  tight.max_bytes = alone.bytes * 5 / 2;
  FlamingoSubgoalPolicy p(shared_model(), shared_tokenizer(), 1, "small", "test", tight);
  for (int e = 0; e < 5; ++e) {
    for (size_t n = 0; n <= h16.subgoals.size(); ++n) {
      p.propose_batch({query(level, prefix(h16, n), "ep" + std::to_string(e), true, 1)});
    }
  }
  const CacheStats s = p.cache_stats();
  EXPECT_LE(s.bytes, tight.max_bytes);
  EXPECT_EQ(s.entries, 2U);
  EXPECT_EQ(s.evicted, 3U);
  // The most recent episode is still cached: its next proposal extends it.
  const auto next = p.propose_batch({query(level, h16, "ep4", true, 1)})[0];
  EXPECT_TRUE(next.cache_hit);
}

TEST(FlamingoPolicy, AnEndedEpisodeLeavesTheCache) {
  const std::string level = "DiscoverHiddenBallBlueBoxR2";
  FlamingoSubgoalPolicy p(shared_model(), shared_tokenizer(), 1, "small", "test");
  const EpisodeHistory h = long_history(level, 3);
  for (const auto mode : {server::HistoryMode::kAbstract, server::HistoryMode::kFull}) {
    p.propose_batch({query(level, h, "run/ep", true, 1, mode)});
  }
  p.propose_batch({query(level, h, "run/ep2", true, 1)});
  ASSERT_EQ(p.cache_stats().entries, 3U);
  const std::size_t before = p.cache_stats().bytes;
  p.end_episode("run/ep");  // both of its entries go; "run/ep2" stays
  const CacheStats s = p.cache_stats();
  EXPECT_EQ(s.entries, 1U);
  EXPECT_EQ(s.ended, 2U);
  EXPECT_LT(s.bytes, before);
  EXPECT_FALSE(p.propose_batch({query(level, h, "run/ep", true, 1)})[0].cache_hit);
  EXPECT_TRUE(p.propose_batch({query(level, h, "run/ep2", true, 1)})[0].cache_hit);
}

TEST(FlamingoPolicy, RecycledCacheEntriesGiveTheStatelessAnswers) {
  // One entry for two interleaved episodes: every switch evicts the other episode's entry and
  // reuses its model state.
  FlamingoSubgoalPolicy cached(
      shared_model(), shared_tokenizer(), 1, "small", "test",
      EpisodeCacheOptions{std::size_t{512} << 20, 1, std::chrono::hours(1)});
  FlamingoSubgoalPolicy plain(shared_model(), shared_tokenizer(), 1, "small", "test",
                              EpisodeCacheOptions{0, 0, std::chrono::seconds(1)});
  const std::string level = "MoveToNeighborClosedRoomR2";
  const EpisodeHistory a = simulate(level, 8, 3), b = simulate(level, 9, 3);
  for (size_t n = 0; n <= std::min(a.subgoals.size(), b.subgoals.size()); ++n) {
    for (const auto* h : {&a, &b}) {
      const std::string id = h == &a ? "a" : "b";
      expect_same(cached.propose_batch({query(level, prefix(*h, n), id, false, 5 + n)})[0],
                  plain.propose_batch({query(level, prefix(*h, n), id, false, 5 + n)})[0],
                  id + " n=" + std::to_string(n));
    }
  }
  const CacheStats s = cached.cache_stats();
  EXPECT_EQ(s.entries, 1U);
  EXPECT_GT(s.recycled, 0U);
  EXPECT_EQ(s.recycled, s.evicted) << "same subgoal set and mode: every evicted entry is reused";
}

TEST(FlamingoPolicy, UnreadableQueriesAreRejectedOneByOne) {
  FlamingoSubgoalPolicy p(shared_model(), shared_tokenizer(), 3, "small", "test");
  const std::string level = "DiscoverHiddenBallBlueBoxR2";
  const EpisodeHistory good = simulate(level, 5, 2);
  EpisodeHistory image = good;
  image.subgoals[0].observations[0].kind = server::Observation::Kind::kImage;
  image.subgoals[0].observations[0].image = {2, 2, std::vector<uint8_t>(12, 0)};
  ProposalQuery custom = query(level, good, "c", true, 1);
  auto spec = std::make_shared<server::TaskSpec>();
  spec->subgoals = {{"open the blue box", "OpenBox"}, {"fly to the moon", "GoTo"}};
  custom.task = spec;
  const auto out = p.propose_batch(
      {query(level, good, "a", true, 1), query(level, image, "b", true, 1), custom});
  ASSERT_EQ(out.size(), 3U);
  EXPECT_TRUE(out[0].rejected.empty()) << out[0].rejected;
  EXPECT_EQ(out[0].policy_version, 3U);
  EXPECT_NE(out[1].rejected.find("reads BabyAI symbolic observations (SymbolicObservation, 147 "
                                 "bytes), not images"),
            std::string::npos)
      << out[1].rejected;
  EXPECT_NE(out[2].rejected.find("fly to the moon"), std::string::npos) << out[2].rejected;
  // What GetServerInfo reports for its tasks: symbolic grids, no images.
  const server::ObservationSpec reads = p.observations();
  EXPECT_TRUE(reads.symbolic);
  EXPECT_FALSE(reads.images);
}

// A history beyond the model's image capacity is a typed refusal: what ran out and by how
// much, so that the server answers OUT_OF_RANGE instead of INVALID_ARGUMENT.
TEST(FlamingoPolicy, AHistoryBeyondTheCapacitySaysWhatRanOut) {
  FlamingoSubgoalPolicy p(shared_model(), shared_tokenizer(), 3, "small", "test");
  const std::string level = "DiscoverHiddenBallBlueBoxR2";
  EpisodeHistory long_one = simulate(level, 5, 1);
  auto& seen = long_one.subgoals[0].observations;
  while (seen.size() < 200) seen.push_back(seen.front());
  const auto limit = static_cast<uint64_t>(shared_model()->config().resampler.num_media_embeds);
  for (const char* episode : {"", "cached"}) {  // the stateless and the cached path
    const auto out = p.propose_batch(
        {query(level, long_one, episode, true, 1, server::HistoryMode::kFull),
         query(level, simulate(level, 5, 2), "short", true, 1, server::HistoryMode::kFull)});
    ASSERT_EQ(out.size(), 2U);
    EXPECT_EQ(out[0].capacity.resource, "images") << out[0].rejected;
    EXPECT_EQ(out[0].capacity.needed, 201U);  // the first observation and 200 after it
    EXPECT_EQ(out[0].capacity.limit, limit);
    EXPECT_NE(out[0].rejected.find("the model reads"), std::string::npos) << out[0].rejected;
    EXPECT_TRUE(out[1].rejected.empty()) << out[1].rejected;
    EXPECT_TRUE(out[1].capacity.resource.empty());
  }
}

TEST(FlamingoPolicy, PassesTheServersProbeOnEveryDefaultTask) {
  FlamingoSubgoalPolicy p(shared_model(), shared_tokenizer(), 2, "small", "test");
  for (const server::TaskSpec& t : level_tasks()) {
    EXPECT_NO_THROW(server::PolicyTable::validate(p, t)) << t.name;
  }
  const server::ModelSummary m = p.model();
  EXPECT_EQ(m.preset, "small");
  EXPECT_GT(m.parameters, 0U);
  EXPECT_GT(m.max_images, 0U);
  EXPECT_NE(p.describe().find("version 2"), std::string::npos);
}

TEST(FlamingoPolicy, DefaultTasksMatchTheLevelsSubgoalSets) {
  // The trainer learns a level's own set in its order; the server's tasks must agree, and so
  // must the generic server tests' copy of them.
  const auto tasks = level_tasks(), fixture = vlmhrl::testing::level_tasks_fixture();
  ASSERT_EQ(tasks.size(), fixture.size());
  for (size_t k = 0; k < tasks.size(); ++k) {
    EXPECT_EQ(tasks[k].name, fixture[k].name);
    ASSERT_EQ(tasks[k].subgoals.size(), fixture[k].subgoals.size()) << tasks[k].name;
    for (size_t i = 0; i < tasks[k].subgoals.size(); ++i) {
      EXPECT_EQ(tasks[k].subgoals[i].text, fixture[k].subgoals[i].text);
      EXPECT_EQ(tasks[k].subgoals[i].skill, fixture[k].subgoals[i].skill);
    }
  }
  for (const server::TaskSpec& t : tasks) {
    auto level = env::make_level(t.name);
    ASSERT_EQ(level->subgoals().size(), t.subgoals.size()) << t.name;
    for (size_t i = 0; i < t.subgoals.size(); ++i) {
      EXPECT_EQ(level->subgoals()[i].text, t.subgoals[i].text) << t.name << " " << i;
      EXPECT_EQ(env::skill_name(level->subgoals()[i].skill), t.subgoals[i].skill) << t.name;
    }
  }
}

TEST(FlamingoPolicy, ConcurrentCallsOnOneEpisodeGiveTheStatelessAnswers) {
  FlamingoSubgoalPolicy cached(shared_model(), shared_tokenizer(), 1, "small", "test");
  FlamingoSubgoalPolicy plain(shared_model(), shared_tokenizer(), 1, "small", "test",
                              EpisodeCacheOptions{0, 0, std::chrono::seconds(1)});
  const std::string level = "MoveToNeighborClosedRoomR2";
  const EpisodeHistory h = simulate(level, 8, 4);
  std::vector<server::Proposal> expected;
  for (size_t n = 0; n <= h.subgoals.size(); ++n) {
    expected.push_back(plain.propose_batch({query(level, prefix(h, n), "e", false, 42)})[0]);
  }
  std::vector<std::vector<server::Proposal>> got(2);
  std::vector<std::thread> threads;
  for (int t = 0; t < 2; ++t) {
    threads.emplace_back([&, t] {
      for (int round = 0; round < 2; ++round) {
        for (size_t n = 0; n <= h.subgoals.size(); ++n) {
          got[t].push_back(cached.propose_batch({query(level, prefix(h, n), "e", false, 42)})[0]);
        }
      }
    });
  }
  for (auto& th : threads) th.join();
  for (int t = 0; t < 2; ++t) {
    ASSERT_EQ(got[t].size(), 2 * expected.size());
    for (size_t i = 0; i < got[t].size(); ++i) {
      expect_same(got[t][i], expected[i % expected.size()], "thread " + std::to_string(t));
    }
  }
}

}  // namespace
}  // namespace vlmhrl::server_app
