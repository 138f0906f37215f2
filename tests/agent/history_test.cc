// The history view reproduces the worked example of the history format: ids, media
// locations, media time (tau) and decision positions, in both modes and both styles.
#include "vlmhrl/agent/history.h"

#include <gtest/gtest.h>

#include <vector>

#include "vlmhrl/model/bpe_tokenizer.h"

namespace vlmhrl::agent {
namespace {

const model::BpeTokenizer& tokenizer() {
  static const model::BpeTokenizer tok = model::BpeTokenizer::from_default_dir();
  return tok;
}

std::vector<int> positions_of_ones(const std::vector<uint8_t>& v) {
  std::vector<int> out;
  for (size_t i = 0; i < v.size(); ++i)
    if (v[i]) out.push_back(static_cast<int>(i));
  return out;
}

// Mission "pick up the red ball": "go to the red ball" took 3 steps and succeeded, then
// "pick up the red ball" took 1 step and succeeded.
HistoryBuilder worked_example(HistoryMode mode, HistoryStyle style) {
  HistoryBuilder b(tokenizer(), mode, style);
  b.start("pick up the red ball");
  b.add_subgoal("go to the red ball", 3, SubgoalOutcome::kSuccess);
  b.add_subgoal("pick up the red ball", 1, SubgoalOutcome::kSuccess);
  return b;
}

TEST(History, AuthorStyleFullHistoryMatchesWorkedExample) {
  const auto b = worked_example(HistoryMode::kFull, HistoryStyle::kAuthor);
  const auto& h = b.history();
  const std::vector<int32_t> expected_ids = {
      58, 3448,  273,  3725,  25,   2361, 37057, 25,   2298, 510, 262,  2266, 2613, 91,    9060,
      91, 58,    9688, 60,    2188, 284,  262,   2266, 2613, 0,   91,   9060, 9060, 9060,  91,
      58, 33244, 60,   27729, 510,  262,  2266,  2613, 0,    91,  9060, 91,   58,   33244, 60};
  EXPECT_EQ(h.ids, expected_ids);
  EXPECT_EQ(positions_of_ones(h.media_locations), (std::vector<int>{13, 25, 27, 28, 39}));
  EXPECT_EQ(h.decision_positions, (std::vector<int32_t>{18, 32, 44}));
  const std::vector<MediaRef> media = {{-1, 0}, {0, 0}, {0, 1}, {0, 2}, {1, 0}};
  EXPECT_EQ(h.media, media);

  const auto tau = media_time(h.media_locations);
  ASSERT_EQ(tau.size(), 45u);
  for (int t = 0; t <= 12; ++t) EXPECT_EQ(tau[t], 0) << t;
  for (int t = 13; t <= 24; ++t) EXPECT_EQ(tau[t], 1) << t;
  for (int t = 25; t <= 26; ++t) EXPECT_EQ(tau[t], 2) << t;
  EXPECT_EQ(tau[27], 3);
  for (int t = 28; t <= 38; ++t) EXPECT_EQ(tau[t], 4) << t;
  for (int t = 39; t <= 44; ++t) EXPECT_EQ(tau[t], 5) << t;
}

TEST(History, AbstractHistoryKeepsFirstAndLastFrame) {
  const auto b = worked_example(HistoryMode::kAbstract, HistoryStyle::kAuthor);
  const auto& h = b.history();
  const std::vector<MediaRef> media = {{-1, 0}, {0, 0}, {0, 2}, {1, 0}, {1, 0}};
  EXPECT_EQ(h.media, media);
  // Both subgoal groups are "|imageimage|": 91 9060 9060 91.
  const std::vector<int32_t> group = {91, 9060, 9060, 91};
  EXPECT_EQ(std::vector<int32_t>(h.ids.begin() + 25, h.ids.begin() + 29), group);
  EXPECT_EQ(std::vector<int32_t>(h.ids.begin() + 38, h.ids.begin() + 42), group);
  EXPECT_EQ(positions_of_ones(h.media_locations), (std::vector<int>{13, 25, 27, 38, 40}));
  EXPECT_EQ(h.decision_positions, (std::vector<int32_t>{18, 31, 44}));
}

TEST(History, PaperStyleDropsPrefixAndExclamation) {
  const auto b = worked_example(HistoryMode::kFull, HistoryStyle::kPaper);
  const std::vector<int32_t> expected_start = {27729, 510,   262,  2266, 2613, 91,  9060,  91,
                                               58,    10434, 60,   2188, 284,  262, 2266,  2613,
                                               91,    9060,  9060, 9060, 91,   58,  33244, 60};
  const auto& ids = b.history().ids;
  ASSERT_GE(ids.size(), expected_start.size());
  EXPECT_EQ(std::vector<int32_t>(ids.begin(), ids.begin() + expected_start.size()), expected_start);
  EXPECT_EQ(b.history().decision_positions.front(), 10);
}

TEST(History, AppendingNeverChangesEarlierTokens) {
  HistoryBuilder b(tokenizer(), HistoryMode::kFull);
  b.start("put the green ball next to the blue box");
  const auto prefix = b.history().ids;
  b.add_subgoal("pick up the green ball", 5, SubgoalOutcome::kSuccess);
  const auto after_one = b.history().ids;
  b.add_subgoal("drop the green ball next to the blue box", 16, SubgoalOutcome::kFailure);
  const auto& ids = b.history().ids;
  EXPECT_TRUE(std::equal(prefix.begin(), prefix.end(), ids.begin()));
  EXPECT_TRUE(std::equal(after_one.begin(), after_one.end(), ids.begin()));
  EXPECT_EQ(b.history().media.size(), 1u + 5u + 16u);
  EXPECT_EQ(positions_of_ones(b.history().media_locations).size(), b.history().media.size());
  EXPECT_EQ(b.history().decision_positions.size(), 3u);
  // "[Failure]" ends the history: 58 50015 60.
  EXPECT_EQ(std::vector<int32_t>(ids.end() - 3, ids.end()), (std::vector<int32_t>{58, 50015, 60}));
}

TEST(History, RejectsBadInput) {
  HistoryBuilder b(tokenizer(), HistoryMode::kFull);
  EXPECT_THROW(b.add_subgoal("go to the red ball", 1, SubgoalOutcome::kSuccess), std::logic_error);
  b.start("go to the red ball");
  EXPECT_THROW(b.add_subgoal("go to the red ball", 0, SubgoalOutcome::kSuccess),
               std::invalid_argument);
  EXPECT_EQ(outcome_text(SubgoalOutcome::kInProgress), "[InProgress]");
}

}  // namespace
}  // namespace vlmhrl::agent
