// The `vlmhrl` CLI and client library against an in-process server on 127.0.0.1.
#include "vlmhrl/client/cli.h"

#include <google/protobuf/util/json_util.h>
#include <gtest/gtest.h>

#include <fstream>
#include <map>
#include <sstream>
#include <thread>

#include "../server/test_support.h"
#include "vlmhrl/client/client.h"
#include "vlmhrl/server/policy_table.h"
#include "vlmhrl/server/store.h"

namespace vlmhrl::client {
namespace {

using vlmhrl::testing::Running;

struct Result {
  int code;
  std::string out;
  std::string err;
};

class CliTest : public ::testing::Test {
 protected:
  std::filesystem::path dir = vlmhrl::testing::temp_dir("cli");
  std::shared_ptr<vlmhrl::testing::TestBackend> backend =
      std::make_shared<vlmhrl::testing::TestBackend>();
  std::unique_ptr<Running> running;

  void start(server::ServerConfig config) {
    server::ServerComponents comp;
    comp.backends[server::TrainTarget::kHighLevel] = backend;
    running = std::make_unique<Running>(std::move(config), comp);
  }
  void SetUp() override {
    backend->iterations = 4;
    backend->step_ms = 10;
  }
  void TearDown() override {
    running.reset();
    std::filesystem::remove_all(dir);
  }
  Result cli(std::vector<std::string> args, const std::atomic<bool>* interrupted = nullptr) {
    args.insert(args.begin(), {"--server", running->address()});
    std::ostringstream out, err;
    const int code = run_cli(args, {out, err, interrupted, false});
    return {code, out.str(), err.str()};
  }
  std::string write_json(const std::string& name, const google::protobuf::Message& m) {
    std::string json;
    EXPECT_TRUE(google::protobuf::util::MessageToJsonString(m, &json).ok());
    const auto path = dir / name;
    std::ofstream(path) << json;
    return path.string();
  }
};

std::string hex(const std::string& bytes) {
  static const char* d = "0123456789abcdef";
  std::string s;
  for (unsigned char c : bytes) {
    s.push_back(d[c >> 4]);
    s.push_back(d[c & 15]);
  }
  return s;
}

TEST_F(CliTest, InfoAndHealth) {
  start(vlmhrl::testing::test_config(dir));
  Result r = cli({"info"});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.out.find("task GoToBallNeighborOpenRoomR2"), std::string::npos) << r.out;
  // The test server's uniform-random policy reads anything.
  EXPECT_NE(r.out.find("reads symbolic grids, images (PNG, JPEG, RAW_RGB; any size)"),
            std::string::npos)
      << r.out;
  EXPECT_NE(r.out.find("drop next to the blue box  (DropNextTo)"), std::string::npos);
  EXPECT_NE(r.out.find("receive 67108864 B"), std::string::npos);
  r = cli({"--json", "info"});
  ASSERT_EQ(r.code, 0);
  v1::ServerInfo info;
  ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(r.out, &info).ok()) << r.out;
  EXPECT_EQ(info.tasks_size(), 3);
  r = cli({"health"});
  EXPECT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(r.out, "liveness: SERVING\nreadiness: SERVING\n");
  r = cli({"health", "--service", "nope.Service"});
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.out.find("SERVICE_UNKNOWN"), std::string::npos);
}

TEST_F(CliTest, ReadinessReflectsAMissingPolicy) {
  auto config = vlmhrl::testing::test_config(dir);
  config.policy = "none";
  start(config);
  const Result r = cli({"health"});
  EXPECT_EQ(r.code, 1);
  EXPECT_EQ(r.out, "liveness: SERVING\nreadiness: NOT_SERVING\n");
}

TEST_F(CliTest, ProposeFromFlagsAndFromJson) {
  start(vlmhrl::testing::test_config(dir));
  Result r = cli({"propose", "--task", vlmhrl::testing::kTask, "--goal", "pick up the red ball",
                  "--obs-hex", hex(vlmhrl::testing::valid_grid()), "--episode", "e1", "--run", "r1",
                  "--seed", "9"});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(r.out.rfind("subgoal ", 0), 0U) << r.out;
  EXPECT_NE(r.out.find("policy v1"), std::string::npos);
  const auto path = write_json("propose.json", vlmhrl::testing::propose_request("e2", 2));
  r = cli({"--json", "propose", "--request", path, "--seed", "9"});
  ASSERT_EQ(r.code, 0) << r.err;
  v1::ProposeSubgoalResponse resp;
  ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(r.out, &resp).ok()) << r.out;
  EXPECT_EQ(resp.subgoal_seq(), 2U);
  EXPECT_EQ(resp.probs_size(), 3);
  // A server-side rejection is exit 1 with the status on stderr.
  r = cli({"propose", "--task", "Nope", "--goal", "g", "--obs-hex",
           hex(vlmhrl::testing::valid_grid())});
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("NOT_FOUND"), std::string::npos) << r.err;
  // A usage error is exit 2.
  r = cli({"propose", "--task", "X"});
  EXPECT_EQ(r.code, 2);
}

TEST_F(CliTest, ReportTwiceIsADuplicate) {
  start(vlmhrl::testing::test_config(dir));
  const auto path = write_json("report.json", vlmhrl::testing::report_request("ep", 0));
  Result r = cli({"report", "--request", path});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(r.out.rfind("stored: 1 subgoals", 0), 0U) << r.out;
  r = cli({"--json", "report", "--request", path});
  ASSERT_EQ(r.code, 0) << r.err;
  v1::ReportSubgoalResultResponse resp;
  ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(r.out, &resp).ok());
  EXPECT_TRUE(resp.duplicate());
  EXPECT_EQ(running->server->store().count_reports(), 1U);
}

TEST_F(CliTest, TrainFollowsProgressUntilTheJobEnds) {
  start(vlmhrl::testing::test_config(dir));
  Result r = cli({"train", "--target", "high-level", "--level", vlmhrl::testing::kTask, "--frames",
                  "400", "--label", "cli"});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.err.find("started job-"), std::string::npos);
  EXPECT_NE(r.out.find("400/400 frames"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("[##############################] 100.0%"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("SUCCEEDED\n"), std::string::npos);
  r = cli({"jobs"});
  ASSERT_EQ(r.code, 0);
  EXPECT_NE(r.out.find("SUCCEEDED  HIGH_LEVEL DiscoverHiddenBallBlueBoxR2  \"cli\""),
            std::string::npos)
      << r.out;
  r = cli({"--json", "jobs", "--state", "failed"});
  ASSERT_EQ(r.code, 0);
  v1::ListTrainJobsResponse none;
  ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(r.out, &none).ok()) << r.out;
  EXPECT_EQ(none.jobs_size(), 0);
  backend->fail_with = "out of memory";
  r = cli({"train", "--target", "high-level", "--level", vlmhrl::testing::kTask});
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("out of memory"), std::string::npos) << r.err;
  r = cli({"train", "--target", "skill", "--skill", "GoTo"});
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("FAILED_PRECONDITION"), std::string::npos) << r.err;
  r = cli({"train", "--target", "wizard"});
  EXPECT_EQ(r.code, 2);
}

TEST_F(CliTest, InterruptDetachesAndTheJobGoesOn) {
  backend->iterations = 100000;
  backend->step_ms = 5;
  start(vlmhrl::testing::test_config(dir));
  std::atomic<bool> interrupted{false};
  std::thread ctrl_c([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
    interrupted = true;
  });
  const Result r =
      cli({"train", "--target", "high-level", "--level", vlmhrl::testing::kTask}, &interrupted);
  ctrl_c.join();
  EXPECT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.err.find("detached from job-"), std::string::npos) << r.err;
  const std::string id = r.err.substr(r.err.find("job-"), 10);
  Result jobs = cli({"--json", "jobs", "--state", "running"});
  ASSERT_EQ(jobs.code, 0);
  EXPECT_NE(jobs.out.find(id), std::string::npos) << "the job is still running";
  Result c = cli({"cancel", id});
  EXPECT_EQ(c.code, 0) << c.err;
  EXPECT_NE(c.out.find("cancel requested: " + id), std::string::npos) << c.out;
  Result w = cli({"watch", id});
  EXPECT_EQ(w.code, 1) << "a cancelled job is not a success";
  EXPECT_NE(w.out.find(id + " CANCELLED"), std::string::npos) << w.out;
  Result again = cli({"cancel", id});
  EXPECT_EQ(again.code, 1);
  EXPECT_NE(again.err.find("already ended"), std::string::npos);
}

TEST_F(CliTest, ErrorsNameTheValidValues) {
  start(vlmhrl::testing::test_config(dir));
  Result r = cli({"bogus"});
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find("unknown command 'bogus' (commands: propose, report, train, jobs, watch, "
                       "cancel, health, info"),
            std::string::npos)
      << r.err;
  r = cli({"train", "--target", "highlevel", "--level", vlmhrl::testing::kTask});
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(
      r.err.find("--target: unknown value \"highlevel\" (valid: high-level, skill, baseline)"),
      std::string::npos)
      << r.err;
  r = cli({"jobs", "--state", "done"});
  EXPECT_NE(r.err.find("(valid: queued, running, succeeded, failed, cancelled)"), std::string::npos)
      << r.err;
  r = cli({"propose", "--task", "Nope", "--goal", "g", "--obs-hex",
           hex(vlmhrl::testing::valid_grid())});
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("unknown task \"Nope\" (tasks: "), std::string::npos) << r.err;
  r = cli({"train", "--target", "high-level", "--level", "Nope"});
  EXPECT_NE(r.err.find("unknown level \"Nope\" (levels: "), std::string::npos) << r.err;
  // --level needs a binary built with the environment; this in-process CLI has none.
  r = cli({"propose", "--level", vlmhrl::testing::kTask});
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find("this build has no environment"), std::string::npos) << r.err;
}

TEST_F(CliTest, HelpShowsTheProgramNameAndEveryDefault) {
  start(vlmhrl::testing::test_config(dir));
  Result r = cli({"--help"});
  EXPECT_EQ(r.code, 0);
  EXPECT_NE(r.out.find("Usage: vlmhrl "), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("10000"), std::string::npos) << "the --timeout-ms default: " << r.out;
  r = cli({"propose", "--help"});
  EXPECT_NE(r.out.find("--level-seed"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("--level-seed UINT=1"), std::string::npos) << "its default: " << r.out;
}

TEST_F(CliTest, JsonIsOneDocumentPerLineForEveryCommand) {
  start(vlmhrl::testing::test_config(dir));
  auto lines_of = [](const std::string& out) {
    std::vector<std::string> lines;
    std::istringstream in(out);
    for (std::string l; std::getline(in, l);) lines.push_back(l);
    return lines;
  };
  Result r = cli({"--json", "health"});
  ASSERT_EQ(r.code, 0) << r.err;
  ASSERT_EQ(lines_of(r.out).size(), 1U) << r.out;
  EXPECT_EQ(r.out,
            "{\"serving\":true,\"checks\":[{\"check\":\"liveness\",\"service\":\"\",\"status\":"
            "\"SERVING\"},{\"check\":\"readiness\",\"service\":\"vlmhrl.v1.SubgoalService\","
            "\"status\":\"SERVING\"}]}\n");
  r = cli({"--json", "info"});
  ASSERT_EQ(lines_of(r.out).size(), 1U) << r.out;
  r = cli({"--json", "train", "--target", "high-level", "--level", vlmhrl::testing::kTask,
           "--frames", "400"});
  ASSERT_EQ(r.code, 0) << r.err;
  const auto lines = lines_of(r.out);
  ASSERT_GE(lines.size(), 2U) << r.out;
  v1::TrainJob job;
  ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(lines[0], &job).ok()) << lines[0];
  for (std::size_t i = 1; i < lines.size(); ++i) {
    v1::TrainProgress p;
    ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(lines[i], &p).ok()) << lines[i];
    // Defaults included: a zero field is printed, not dropped.
    EXPECT_NE(lines[i].find("\"eval_return_mean\""), std::string::npos) << lines[i];
  }
}

TEST_F(CliTest, WithoutATerminalEachIterationIsOneLine) {
  backend->iterations = 6;
  start(vlmhrl::testing::test_config(dir));
  const Result r = cli(
      {"train", "--target", "high-level", "--level", vlmhrl::testing::kTask, "--frames", "600"});
  ASSERT_EQ(r.code, 0) << r.err;
  std::map<std::string, int> seen;  // "iter N STATE" -> lines
  std::istringstream in(r.out);
  for (std::string l; std::getline(in, l);) {
    const auto at = l.find("  iter ");
    if (at == std::string::npos) continue;
    const std::string iter = l.substr(at, l.find(' ', at + 7) - at);
    const std::string state = l.find("SUCCEEDED") != std::string::npos ? "done" : "running";
    ++seen[iter + state];
  }
  for (const auto& [key, n] : seen)
    EXPECT_EQ(n, 1) << key << " printed " << n << " times:\n" << r.out;
  EXPECT_GE(seen.size(), 6U) << r.out;
}

TEST_F(CliTest, ProposeLevelBuildsTheObservationFromTheSource) {
  start(vlmhrl::testing::test_config(dir));
  std::ostringstream out, err;
  std::string asked;
  const LevelStartSource levels = [&](const std::string& level, std::uint64_t seed) {
    asked = level + "/" + std::to_string(seed);
    return LevelStart{"pick up the red ball", vlmhrl::testing::valid_grid()};
  };
  const int code = run_cli({"--server", running->address(), "propose", "--level",
                            vlmhrl::testing::kTask, "--level-seed", "7"},
                           {out, err, nullptr, false}, levels);
  EXPECT_EQ(code, 0) << err.str();
  EXPECT_EQ(asked, std::string(vlmhrl::testing::kTask) + "/7");
  EXPECT_EQ(out.str().rfind("subgoal ", 0), 0U) << out.str();
}

TEST_F(CliTest, TokenIsSentForAdminCalls) {
  auto config = vlmhrl::testing::test_config(dir);
  config.admin_token = "abc";
  start(config);
  Result r =
      cli({"train", "--detach", "--target", "high-level", "--level", vlmhrl::testing::kTask});
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("UNAUTHENTICATED"), std::string::npos);
  r = cli({"--token", "abc", "train", "--detach", "--target", "high-level", "--level",
           vlmhrl::testing::kTask});
  EXPECT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(r.out.rfind("job-", 0), 0U) << r.out;
}

TEST(ProgressLine, ShowsFractionFramesAndState) {
  v1::TrainProgress p;
  p.set_frames(250);
  p.set_target_frames(1000);
  p.set_iteration(3);
  p.set_state(v1::JOB_STATE_RUNNING);
  p.set_message("evaluating");
  ProgressStyle narrow;
  narrow.bar_width = 20;
  const std::string line = progress_line(p, narrow);
  EXPECT_EQ(line.rfind("[#####...............]  25.0%  250/1000 frames  iter 3", 0), 0U) << line;
  EXPECT_NE(line.find("RUNNING  evaluating"), std::string::npos) << line;
  EXPECT_EQ(line.find("published"), std::string::npos) << "nothing published yet: " << line;
  p.set_policy_version(4);
  EXPECT_NE(progress_line(p, narrow).find("published v4  RUNNING"), std::string::npos);
}

TEST(ProgressLine, NeverPastTheTargetAndWithinTheTerminal) {
  v1::TrainProgress p;
  p.set_frames(6210);
  p.set_target_frames(6000);
  p.set_iteration(12);
  p.set_state(v1::JOB_STATE_SUCCEEDED);
  p.set_eval_return_mean(0.5);
  p.set_message(std::string(300, 'x'));
  ProgressStyle style;
  const std::string full = progress_line(p, style);
  EXPECT_NE(full.find("100.0%  6000/6000 frames (+210)  iter 12"), std::string::npos) << full;
  EXPECT_NE(full.find("eval 0.500 (success 0.00)"), std::string::npos) << full;
  style.max_columns = 79;
  const std::string cut = progress_line(p, style);
  EXPECT_EQ(cut.size(), 79U);
  EXPECT_EQ(cut.substr(76), "...");
  // A REPORTED job has no evaluations: its line shows the reported return instead.
  style.evaluations = false;
  p.set_train_return_mean(0.25);
  const std::string reported = progress_line(p, ProgressStyle{30, 0, false});
  EXPECT_EQ(reported.find("eval"), std::string::npos) << reported;
  EXPECT_NE(reported.find("reported return 0.250"), std::string::npos) << reported;
}

TEST(ClientLibrary, UnreachableServerIsUnavailable) {
  ClientOptions o;
  o.target = "127.0.0.1:1";
  o.timeout = std::chrono::milliseconds(500);
  Client c(o);
  Health h = Health::kServing;
  const grpc::Status st = c.health("", &h);
  EXPECT_FALSE(st.ok());
  EXPECT_EQ(h, Health::kUnknown);
}

TEST(ClientLibrary, CapacityDetailIsReadFromOutOfRangeOnly) {
  v1::CapacityExceeded c;
  c.set_resource("tokens");
  c.set_needed(1100);
  c.set_limit(1024);
  v1::ErrorStatus details;
  details.set_code(static_cast<int>(grpc::StatusCode::OUT_OF_RANGE));
  details.add_details()->PackFrom(c);
  const std::string bytes = details.SerializeAsString();
  const auto got = capacity_exceeded(grpc::Status(grpc::StatusCode::OUT_OF_RANGE, "m", bytes));
  ASSERT_TRUE(got.has_value());
  EXPECT_EQ(got->resource(), "tokens");
  EXPECT_EQ(got->needed(), 1100U);
  EXPECT_EQ(got->limit(), 1024U);
  EXPECT_FALSE(capacity_exceeded(grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, "m", bytes)));
  EXPECT_FALSE(capacity_exceeded(grpc::Status(grpc::StatusCode::OUT_OF_RANGE, "m")));
}

}  // namespace
}  // namespace vlmhrl::client
