// What the server says about itself is true: policy versions survive restarts with unchanged
// weights, the metrics follow the store and the episodes live now, and a taken port fails the
// start with the address in the message.
#include <gtest/gtest.h>

#include <sstream>
#include <string>

#include "test_support.h"
#include "vlmhrl/server/metrics.h"
#include "vlmhrl/server/policy_table.h"
#include "vlmhrl/server/store.h"

namespace vlmhrl::server {
namespace {

using testing::report_request;
using testing::Running;
using testing::temp_dir;
using testing::test_config;

// The value of one series ("name" or "name{labels}") in a scrape; -1 when absent.
double metric(const std::string& scrape, const std::string& series) {
  std::istringstream lines(scrape);
  for (std::string line; std::getline(lines, line);) {
    if (line.rfind(series + " ", 0) == 0) return std::stod(line.substr(series.size() + 1));
  }
  return -1.0;
}

grpc::Status report(Running& r, const v1::ReportSubgoalResultRequest& req) {
  grpc::ClientContext ctx;
  testing::set_deadline(ctx);
  v1::ReportSubgoalResultResponse resp;
  return r.subgoal->ReportSubgoalResult(&ctx, req, &resp);
}

class HonestStateTest : public ::testing::Test {
 protected:
  std::filesystem::path dir = temp_dir("honest");
  void TearDown() override { std::filesystem::remove_all(dir); }
};

// Components whose initial policy is a uniform policy standing for the weights `identity`.
ServerComponents weights(const std::string& identity) {
  ServerComponents c;
  c.initial_policy_identity = identity;
  c.make_policy = [](std::uint64_t version) {
    return std::make_shared<UniformRandomPolicy>(version);
  };
  return c;
}

TEST_F(HonestStateTest, PolicyVersionIsStableAcrossRestartsWithUnchangedWeights) {
  ServerConfig config = test_config(dir);
  std::uint64_t uniform = 0;
  for (int start = 0; start < 3; ++start) {
    Running r(config);
    if (start == 0) uniform = r.server->policies().version("");
    EXPECT_EQ(r.server->policies().version(""), uniform) << "start " << start;
  }
  config.policy = "flamingo";  // served through make_policy
  std::uint64_t a = 0, b = 0;
  {
    Running r(config, weights("weights A"));
    a = r.server->policies().version("");
    EXPECT_GT(a, uniform);
  }
  {
    Running r(config, weights("weights A"));
    EXPECT_EQ(r.server->policies().version(""), a);
  }
  {
    Running r(config, weights("weights B"));  // new weights: a version never seen before
    b = r.server->policies().version("");
    EXPECT_GT(b, a);
  }
  {
    Running r(config, weights("weights B"));
    EXPECT_EQ(r.server->policies().version(""), b);
  }
  {
    ServerComponents unnamed = weights("");  // no identity: a fresh version each start
    Running r(config, unnamed);
    EXPECT_GT(r.server->policies().version(""), b);
  }
}

TEST_F(HonestStateTest, MetricsFollowTheStoreAndTheLiveEpisodes) {
  ServerConfig config = test_config(dir);
  {
    Running r(config);
    for (unsigned seq = 0; seq < 3; ++seq) ASSERT_TRUE(report(r, report_request("old", seq)).ok());
  }
  Running r(config);
  EXPECT_EQ(metric(r.server->metrics().scrape(), "vlmhrl_reports_in_database"), 3.0);
  ASSERT_TRUE(report(r, report_request("a", 0)).ok());
  ASSERT_TRUE(report(r, report_request("b", 0)).ok());
  std::string text = r.server->metrics().scrape();
  EXPECT_EQ(metric(text, "vlmhrl_reports_in_database"),
            static_cast<double>(r.server->store().count_reports()));
  EXPECT_EQ(metric(text, "vlmhrl_reports_in_database"), 5.0);
  EXPECT_EQ(metric(text, "vlmhrl_active_episodes"), 2.0);
  // Episode "a" ends with its final report: one episode is live.
  ASSERT_TRUE(report(r, report_request("a", 1, /*done=*/true)).ok());
  text = r.server->metrics().scrape();
  EXPECT_EQ(metric(text, "vlmhrl_active_episodes"), 1.0);
  EXPECT_EQ(metric(text, "vlmhrl_reports_in_database"), 6.0);

  // One default policy serves every task: its cache is reported once, as the default's.
  grpc::ClientContext ctx;
  testing::set_deadline(ctx);
  v1::ProposeSubgoalResponse resp;
  ASSERT_TRUE(r.subgoal->ProposeSubgoal(&ctx, testing::propose_request("c"), &resp).ok());
  text = r.server->metrics().scrape();
  EXPECT_GE(metric(text, "vlmhrl_policy_cache_entries{task=\"default\"}"), 0.0) << text;
  EXPECT_EQ(text.find("vlmhrl_policy_cache_entries{task=\"" + std::string(testing::kTask)),
            std::string::npos);
}

TEST(MetricsTest, JobProgressNeverPassesOne) {
  Metrics m("");
  m.set_job_progress("job-1", 1280, 1000);
  m.set_job_progress("job-2", 250, 1000);
  const std::string text = m.scrape();
  EXPECT_EQ(metric(text, "vlmhrl_train_job_progress_ratio{job=\"job-1\"}"), 1.0);
  EXPECT_EQ(metric(text, "vlmhrl_train_job_progress_ratio{job=\"job-2\"}"), 0.25);
  EXPECT_EQ(metric(text, "vlmhrl_train_job_frames{job=\"job-1\"}"), 1280.0);
}

TEST_F(HonestStateTest, APortInUseFailsTheStartNamingTheAddress) {
  ServerConfig first = test_config(dir);
  first.metrics_listen = "127.0.0.1:0";
  Running a(first);

  ServerConfig second = test_config(dir / "second");
  std::filesystem::create_directories(dir / "second");
  second.listen = a.address();
  Server b(second);
  try {
    b.start();
    ADD_FAILURE() << "a second server started on " << a.address();
  } catch (const std::exception& e) {
    EXPECT_NE(std::string(e.what()).find(a.address()), std::string::npos) << e.what();
  }

  ServerConfig third = test_config(dir / "second");
  const std::string metrics_address = "127.0.0.1:" + std::to_string(a.server->metrics_port());
  third.metrics_listen = metrics_address;
  try {
    Server c(third);
    ADD_FAILURE() << "a second metrics endpoint started on " << metrics_address;
  } catch (const std::exception& e) {
    EXPECT_NE(std::string(e.what()).find(metrics_address), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace vlmhrl::server
