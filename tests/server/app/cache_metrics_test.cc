// The serving policy's per-episode cache shows on /metrics: entries held and the events
// (misses, hits, evictions) since the policy was published.
#include <gtest/gtest.h>

#include "../test_support.h"
#include "vlmhrl/server/metrics.h"
#include "vlmhrl/server_app/flamingo_policy.h"

namespace vlmhrl::server_app {
namespace {

using testing::Running;

TEST(CacheMetrics, EntriesAndEvictionsOfTheServingPolicyAreExported) {
  const auto dir = testing::temp_dir("cache-metrics");
  server::ServerComponents c;
  static const auto tokenizer = load_tokenizer("");
  c.make_policy = [](std::uint64_t version) -> server::PolicyPtr {
    EpisodeCacheOptions cache;
    cache.max_episodes = 1;  // a second episode evicts the first
    return std::make_shared<FlamingoSubgoalPolicy>(make_untrained_flamingo("small", 1), tokenizer,
                                                   version, "small", "untrained", cache);
  };
  server::ServerConfig config = testing::test_config(dir);
  config.policy = "flamingo";
  Running r(config, std::move(c));
  auto propose = [&](const char* episode) {
    grpc::ClientContext ctx;
    testing::set_deadline(ctx, 20000);
    v1::ProposeSubgoalResponse resp;
    v1::ProposeSubgoalRequest req = testing::propose_request(episode);
    // Different goals, so that no episode can reuse the other's cached prefix.
    req.mutable_history()->set_goal(std::string("go to the ") +
                                    (episode[3] == 'a' ? "red" : "blue") + " ball");
    const grpc::Status st = r.subgoal->ProposeSubgoal(&ctx, req, &resp);
    ASSERT_TRUE(st.ok()) << st.error_message();
  };
  // The value of one sample line of the exposition, -1 when absent.
  auto value = [&](const std::string& series) {
    const std::string text = r.server->metrics().scrape();
    const auto at = text.find(series + " ");
    return at == std::string::npos ? -1.0 : std::stod(text.substr(at + series.size() + 1));
  };
  // The default policy serves the task, so its cache is reported as the default's.
  const std::string task = "task=\"default\"";
  auto event = [&](const char* name) {
    return value("vlmhrl_policy_cache_events{event=\"" + std::string(name) + "\"," + task + "}");
  };
  // Publishing probes the policy, so counts start above zero: compare differences.
  propose("ep-a");
  const double misses = event("miss"), evicted = event("evicted"), hits = event("hit");
  ASSERT_GE(misses, 1.0);
  propose("ep-b");  // evicts ep-a
  propose("ep-a");  // rebuilt: evicts ep-b
  EXPECT_EQ(value("vlmhrl_policy_cache_entries{" + task + "}"), 1.0);
  EXPECT_EQ(event("miss") - misses, 2.0);
  EXPECT_EQ(event("evicted") - evicted, 2.0);
  EXPECT_EQ(event("hit") - hits, 0.0);
  EXPECT_EQ(event("expired"), 0.0);
  r.server->shutdown();
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace vlmhrl::server_app
