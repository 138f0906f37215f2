// The server's subgoal text resolver (env's phrase, read from the episode's latest symbolic
// observation) and the reply built from the policy's own text and skill.
#include "vlmhrl/server_app/subgoal_text.h"
#include "vlmhrl/server_app/level_tasks.h"

#include <gtest/gtest.h>

#include "vlmhrl/server/convert.h"
#include "vlmhrl/server/task_registry.h"

namespace vlmhrl::server_app {
namespace {

TEST(SubgoalText, DropNextToNamesTheCarriedObjectOfTheLatestView) {
  server::TaskRegistry registry(level_tasks());
  auto task = registry.find("MoveToNeighborClosedRoomR2");
  ASSERT_TRUE(task);
  const server::SubgoalSpec& drop = task->subgoals[4];
  ASSERT_EQ(drop.skill, "DropNextTo");
  server::EpisodeHistory h;
  EXPECT_EQ(subgoal_text_in_episode(drop, h), "drop next to the blue box");  // nothing carried
  server::SubgoalRecord r;
  server::Observation carried;
  const std::size_t cell = (3 * 7 + 6) * 3;
  carried.grid[cell] = 6;      // ball
  carried.grid[cell + 1] = 0;  // red
  r.observations.push_back(carried);
  h.subgoals.push_back(r);
  EXPECT_EQ(subgoal_text_in_episode(drop, h), "drop the red ball next to the blue box");
  EXPECT_EQ(subgoal_text_in_episode(task->subgoals[0], h), "open the yellow door");
  // A subgoal without a subgoal in the vocabulary keeps its text.
  EXPECT_EQ(subgoal_text_in_episode({"fly to the moon", "GoTo"}, h), "fly to the moon");
}

TEST(SubgoalText, TheReplyCarriesThePolicysTextAndSkill) {
  server::TaskRegistry registry(level_tasks());
  server::ProposalQuery q;
  q.task = registry.find("MoveToNeighborClosedRoomR2");
  server::Proposal p;
  p.subgoal_id = 4;
  p.probs.assign(q.task->subgoals.size(), 0.2F);
  v1::ProposeSubgoalResponse resp;
  server::proposal_to_proto(q, p, 0, &resp);
  EXPECT_EQ(resp.subgoal_text(), "drop next to the blue box");  // no text: the set's
  EXPECT_EQ(resp.skill(), "DropNextTo");
  p.text = "drop the red ball next to the blue box";
  p.skill = "DropNextTo";
  server::proposal_to_proto(q, p, 0, &resp);
  EXPECT_EQ(resp.subgoal_text(), "drop the red ball next to the blue box");
}

}  // namespace
}  // namespace vlmhrl::server_app
