// The SQLite store on its own: idempotence rules, ordering checks, durability on reopen.
#include "vlmhrl/server/store.h"

#include <gtest/gtest.h>

#include <atomic>
#include <thread>
#include <vector>

#include "test_support.h"

namespace vlmhrl::server {
namespace {

Store::ReportRow row(const std::string& episode, std::uint32_t seq, const std::string& blob,
                     bool done = false) {
  Store::ReportRow r;
  r.run_id = "run";
  r.episode_id = episode;
  r.subgoal_seq = seq;
  r.report_blob = blob;
  r.policy_version = 1;
  r.episode_done = done;
  r.episode_return = done ? 1.0 : 0.0;
  if (seq == 0) r.start = Store::EpisodeStartRow{"T", "task-bytes", "goal", "start-bytes", true};
  return r;
}

class StoreTest : public ::testing::Test {
 protected:
  std::filesystem::path dir = testing::temp_dir("store");
  std::string path = (dir / "s.db").string();
  void TearDown() override { std::filesystem::remove_all(dir); }
};

TEST_F(StoreTest, OrderingAndIdempotence) {
  Store s(path);
  using P = Store::PutResult;
  EXPECT_EQ(s.put_report(row("e", 1, "b1")).result, P::kUnknownEpisode);
  auto out = s.put_report(row("e", 0, "b0"));
  EXPECT_EQ(out.result, P::kStored);
  EXPECT_EQ(out.stored_subgoals, 1U);
  EXPECT_EQ(s.put_report(row("e", 0, "b0")).result, P::kDuplicate);
  EXPECT_EQ(s.put_report(row("e", 0, "other")).result, P::kConflict);
  out = s.put_report(row("e", 2, "b2"));
  EXPECT_EQ(out.result, P::kGap);
  EXPECT_EQ(out.stored_subgoals, 1U);
  EXPECT_EQ(s.put_report(row("e", 1, "b1", true)).result, P::kStored);
  EXPECT_EQ(s.put_report(row("e", 2, "b2")).result, P::kEpisodeDone);
  EXPECT_EQ(s.put_report(row("e", 1, "b1", true)).result, P::kDuplicate) << "retries still ack";
  EXPECT_EQ(s.count_reports(), 2U);
  EXPECT_EQ(s.count_episodes(), 1U);
  const auto ep = s.find_episode("run", "e");
  ASSERT_TRUE(ep);
  EXPECT_TRUE(ep->done);
  EXPECT_EQ(ep->stored_subgoals, 2U);
  EXPECT_EQ(ep->task_blob, "task-bytes");
  EXPECT_FALSE(s.find_episode("run", "nope"));
}

TEST_F(StoreTest, EverythingSurvivesReopening) {
  {
    Store s(path);
    for (std::uint32_t i = 0; i < 20; ++i) {
      ASSERT_EQ(s.put_report(row("e", i, "blob" + std::to_string(i))).result,
                Store::PutResult::kStored);
    }
    s.put_job("job-000001", 3, 100, "job-bytes");
    EXPECT_EQ(s.next_job_number(), 1U);
    EXPECT_EQ(s.next_job_number(), 2U);
    s.set_counter("max_policy_version", 9);
  }
  Store s(path);
  EXPECT_EQ(s.count_reports(), 20U);
  const auto blobs = s.episode_reports("run", "e");
  ASSERT_EQ(blobs.size(), 20U);
  EXPECT_EQ(blobs[13], "blob13");
  EXPECT_EQ(s.load_jobs(), std::vector<std::string>{"job-bytes"});
  EXPECT_EQ(s.next_job_number(), 3U);
  EXPECT_EQ(s.get_counter("max_policy_version"), 9U);
  EXPECT_EQ(s.put_report(row("e", 5, "blob5")).result, Store::PutResult::kDuplicate);
}

TEST_F(StoreTest, UnopenablePathNamesThePath) {
  try {
    Store s((dir / "missing-dir" / "x.db").string());
    ADD_FAILURE() << "opened a database in a missing folder";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("missing-dir"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace vlmhrl::server

namespace vlmhrl::server {
namespace {

TEST(StoreFinishedEpisodes, OnlyDoneTrainingEpisodesOfTheTaskInOrder) {
  const auto dir = testing::temp_dir("store-finished");
  {
    Store s((dir / "s.db").string());
    auto put = [&](const std::string& ep, std::uint32_t seq, bool done, bool training,
                   const std::string& task = "T") {
      Store::ReportRow r = row(ep, seq, ep + std::to_string(seq), done);
      if (r.start) {
        r.start->task_name = task;
        r.start->training_enabled = training;
      }
      r.training_enabled = training;
      ASSERT_EQ(s.put_report(r).result, Store::PutResult::kStored) << ep << " " << seq;
    };
    put("a", 0, false, true);
    put("b", 0, true, true);   // done after one subgoal
    put("a", 1, true, true);   // done after b
    put("c", 0, true, false);  // evaluation episode
    put("d", 0, false, true);  // still running
    put("e", 0, true, true, "U");
    const auto rows = s.finished_episodes("T", 0, 10);
    ASSERT_EQ(rows.size(), 2U);
    EXPECT_EQ(rows[0].episode_id, "b");
    EXPECT_EQ(rows[1].episode_id, "a");
    ASSERT_EQ(rows[1].reports.size(), 2U);
    EXPECT_EQ(rows[1].reports[0], "a0");
    EXPECT_EQ(rows[1].reports[1], "a1");
    EXPECT_EQ(rows[1].start_blob, "start-bytes");
    EXPECT_DOUBLE_EQ(rows[1].episode_return, 1.0);
    EXPECT_LE(rows[0].updated_ms, rows[1].updated_ms);
    EXPECT_EQ(s.finished_episodes("T", 0, 1).size(), 1U) << "limit";
    EXPECT_TRUE(s.finished_episodes("T", rows[1].updated_ms + 1, 10).empty()) << "since";
    EXPECT_EQ(s.finished_episodes("U", 0, 10).size(), 1U);
  }
  std::filesystem::remove_all(dir);
}

TEST_F(StoreTest, ConcurrentReportsCommitTogetherAndFailAlone) {
  constexpr int kThreads = 16, kSubgoals = 20;
  {
    Store s(path);
    std::atomic<int> stored{0}, refused{0};
    std::vector<std::thread> threads;
    for (int t = 0; t < kThreads; ++t) {
      threads.emplace_back([&, t] {
        const std::string episode = "e" + std::to_string(t);
        for (std::uint32_t seq = 0; seq < kSubgoals; ++seq) {
          if (seq == 5 && t % 4 == 0) {
            // A report the store refuses with an exception (seq 0 without its start) between
            // the others: it must fail alone, whatever batch it shares.
            Store::ReportRow bad = row("bad" + std::to_string(t), 0, "x");
            bad.start.reset();
            try {
              s.put_report(bad);
            } catch (const std::invalid_argument&) {
              ++refused;
            }
          }
          const std::string blob = std::string(1, 'b') + std::to_string(seq);
          const auto out = s.put_report(row(episode, seq, blob, seq + 1 == kSubgoals));
          if (out.result == Store::PutResult::kStored && out.stored_subgoals == seq + 1) ++stored;
        }
      });
    }
    for (auto& th : threads) th.join();
    EXPECT_EQ(stored.load(), kThreads * kSubgoals);
    EXPECT_EQ(refused.load(), kThreads / 4);
  }
  Store s(path);  // all of it is on disk
  EXPECT_EQ(s.count_reports(), static_cast<std::uint64_t>(kThreads * kSubgoals));
  EXPECT_EQ(s.count_episodes(), static_cast<std::uint64_t>(kThreads));
  EXPECT_EQ(s.episode_reports("run", "e3").size(), static_cast<std::size_t>(kSubgoals));
}

}  // namespace
}  // namespace vlmhrl::server
