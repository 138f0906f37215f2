// `vlmhrl-model flamingo` (agent::flamingo_forward_json) reads a ProposeSubgoalRequest in the
// wire contract's JSON form, as protobuf writes it, and gives the serving policy's own answer.
#include <google/protobuf/util/json_util.h>
#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "vlmhrl/agent/inspect.h"
#include "vlmhrl/agent/skill_executor.h"
#include "vlmhrl/env/levels.h"
#include "vlmhrl/server/convert.h"
#include "vlmhrl/server/task_registry.h"
#include "vlmhrl/server_app/flamingo_policy.h"
#include "vlmhrl/server_app/level_tasks.h"
#include "vlmhrl/v1/subgoal.pb.h"

namespace vlmhrl::server_app {
namespace {

using nlohmann::json;

std::shared_ptr<const model::FlamingoPolicy> shared_model() {
  static const auto m = make_untrained_flamingo("small", 11);
  return m;
}
std::shared_ptr<const model::BpeTokenizer> shared_tokenizer() {
  static const auto t = load_tokenizer("");
  return t;
}

const std::string kLevel = "DiscoverHiddenBallBlueBoxR2";

// A real episode of the level (oracle skills, a seeded order of subgoals) as a request.
v1::ProposeSubgoalRequest episode_request(uint64_t seed, int max_subgoals) {
  auto level = env::make_level(kLevel);
  env::Env e;
  level->reset(e, seed);
  v1::ProposeSubgoalRequest req;
  req.set_episode_id("e");
  req.set_run_id("r");
  req.mutable_task()->set_name(kLevel);
  req.set_history_mode(v1::HISTORY_MODE_ABSTRACT);
  v1::History* h = req.mutable_history();
  h->set_goal(e.mission());
  uint8_t o[147];
  e.observe(o);
  h->mutable_initial_observation()->mutable_symbolic()->set_grid(std::string(o, o + 147));
  agent::OracleSkillExecutor oracle;
  int previous = -1;
  const auto& set = level->subgoals();
  for (int k = 0; k < max_subgoals; ++k) {
    const env::Subgoal& sg = set[static_cast<size_t>((seed + 3 * k) % set.size())];
    const agent::SubgoalRun run = agent::run_subgoal(e, sg, previous, oracle, 16);
    previous = sg.id;
    v1::SubgoalRecord* r = h->add_subgoals();
    r->set_subgoal_seq(static_cast<uint32_t>(k));
    r->set_subgoal_id(static_cast<uint32_t>(sg.id));
    r->set_subgoal_text(run.text);
    r->set_skill(std::string(env::skill_name(sg.skill)));
    r->set_status(run.outcome == agent::SubgoalOutcome::kSuccess ? v1::SUBGOAL_STATUS_SUCCESS
                  : run.outcome == agent::SubgoalOutcome::kFailure
                      ? v1::SUBGOAL_STATUS_FAILURE
                      : v1::SUBGOAL_STATUS_IN_PROGRESS);
    for (int s = 0; s < run.steps; ++s)
      r->add_observations()->mutable_symbolic()->set_grid(std::string(
          run.observations.begin() + 147 * s, run.observations.begin() + 147 * (s + 1)));
    if (run.episode_done) break;
  }
  req.set_subgoal_seq(static_cast<uint32_t>(h->subgoals_size()));
  return req;
}

json as_json(const v1::ProposeSubgoalRequest& req, bool proto_names) {
  google::protobuf::util::JsonPrintOptions o;
  o.preserve_proto_field_names = proto_names;
  std::string text;
  EXPECT_TRUE(google::protobuf::util::MessageToJsonString(req, &text, o).ok());
  return json::parse(text);
}

TEST(FlamingoInspection, TheRequestsJsonFormGivesTheServingPolicysAnswer) {
  for (const auto mode : {v1::HISTORY_MODE_ABSTRACT, v1::HISTORY_MODE_FULL}) {
    v1::ProposeSubgoalRequest req = episode_request(5, 3);
    req.set_history_mode(mode);
    const json out =
        agent::flamingo_forward_json(shared_model(), shared_tokenizer(), as_json(req, false));
    // The same request through the server's own conversion and policy.
    server::TaskRegistry registry(level_tasks());
    const server::ProposalQuery q = server::proposal_query_from_proto(
        req, registry, server::ValidationLimits{}, server::HistoryMode::kAbstract);
    FlamingoSubgoalPolicy policy(shared_model(), shared_tokenizer(), 1, "small", "test");
    server::ProposalQuery stateless = q;
    stateless.episode_key.clear();
    const server::Proposal answer = policy.propose_batch({stateless}).at(0);
    ASSERT_TRUE(answer.rejected.empty()) << answer.rejected;
    const auto& vocabulary = out.at("subgoals");
    ASSERT_EQ(out.at("log_probs").size(), vocabulary.size());
    for (std::size_t i = 0; i < q.task->subgoals.size(); ++i) {
      std::size_t a = 0;
      while (a < vocabulary.size() && vocabulary[a] != q.task->subgoals[i].text) ++a;
      ASSERT_LT(a, vocabulary.size()) << q.task->subgoals[i].text;
      EXPECT_NEAR(std::exp(out["log_probs"][a].get<double>()), answer.probs[i], 1e-6);
    }
    EXPECT_EQ(out["value"].get<float>(), answer.value);
    EXPECT_EQ(out["history_mode"], mode == v1::HISTORY_MODE_FULL ? "full" : "abstract");
    // Declared field names read the same.
    EXPECT_EQ(agent::flamingo_forward_json(shared_model(), shared_tokenizer(), as_json(req, true)),
              out);
  }
}

TEST(FlamingoInspection, UnreadableHistoriesNameTheirField) {
  const auto error = [](const json& in) {
    try {
      agent::flamingo_forward_json(shared_model(), shared_tokenizer(), in);
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  json j = as_json(episode_request(2, 2), false);
  json image = j;
  image["history"]["subgoals"][0]["observations"][0] = {{"image", {{"data", "AAAA"}}}};
  EXPECT_NE(error(image).find("camera image"), std::string::npos);
  json short_grid = j;
  short_grid["history"]["initialObservation"]["symbolic"]["grid"] = "AAAA";
  EXPECT_NE(error(short_grid).find("initial_observation"), std::string::npos);
  json no_goal = j;
  no_goal["history"].erase("goal");
  EXPECT_NE(error(no_goal).find("goal"), std::string::npos);
}

}  // namespace
}  // namespace vlmhrl::server_app
