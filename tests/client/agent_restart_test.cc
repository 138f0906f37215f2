// Integration: a real vlmhrl-server process on loopback, two vlmhrl-agent processes playing
// episodes against it, the server killed (SIGKILL, no chance to flush anything) and restarted
// on the same database mid-run. The agents retry through the outage and finish every
// episode; afterwards every report the server acknowledged is in the database. And agents
// whose skills run on the server through RunSkill.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <map>
#include <random>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <tuple>
#include <vector>

#include "vlmhrl/client/client.h"
#include "vlmhrl/server/store.h"
#ifdef VLMHRL_HAVE_SKILLS
#include "vlmhrl/env/subgoals.h"
#include "vlmhrl/skills/acmodel.h"
#include "vlmhrl/skills/checkpoint.h"
#include "vlmhrl/skills/vocab.h"
#endif

extern char** environ;

namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

#if defined(VLMHRL_SERVER_BIN) && defined(VLMHRL_AGENT_BIN)

pid_t spawn(const std::vector<std::string>& argv, const fs::path& out) {
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_addopen(&fa, 1, out.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
  posix_spawn_file_actions_addopen(&fa, 2, (out.string() + ".err").c_str(),
                                   O_WRONLY | O_CREAT | O_APPEND, 0644);
  std::vector<char*> args;
  for (const std::string& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  pid_t pid = -1;
  const int rc = posix_spawn(&pid, argv[0].c_str(), &fa, nullptr, args.data(), environ);
  posix_spawn_file_actions_destroy(&fa);
  return rc == 0 ? pid : -1;
}

// Exit code, or 128 + signal; -1 when it did not end within `ms`.
int wait_exit(pid_t pid, int ms) {
  const auto t0 = Clock::now();
  for (;;) {
    int status = 0;
    const pid_t r = waitpid(pid, &status, WNOHANG);
    if (r == pid) return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
    if (Clock::now() - t0 > std::chrono::milliseconds(ms)) return -1;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
}

int free_port() {
  std::random_device rd;
  return 40000 + static_cast<int>(rd() % 20000);
}

bool wait_ready(const std::string& addr, int ms) {
  vlmhrl::client::ClientOptions o;
  o.target = addr;
  o.timeout = std::chrono::milliseconds(300);
  vlmhrl::client::Client c(o);
  const auto t0 = Clock::now();
  while (Clock::now() - t0 < std::chrono::milliseconds(ms)) {
    vlmhrl::client::Health h = vlmhrl::client::Health::kUnknown;
    if (c.health("vlmhrl.v1.SubgoalService", &h).ok() && h == vlmhrl::client::Health::kServing) {
      return true;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  return false;
}

std::size_t count_lines(const fs::path& p) {
  std::ifstream in(p);
  std::size_t n = 0;
  std::string line;
  while (std::getline(in, line)) n += line.empty() ? 0 : 1;
  return n;
}

std::string slurp(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

TEST(AgentRestart, NothingAcknowledgedIsLostWhenTheServerIsKilledMidRun) {
  std::random_device rd;
  const fs::path dir =
      fs::temp_directory_path() / ("vlmhrl-restart-" + std::to_string(rd()) + std::to_string(rd()));
  fs::create_directories(dir);
  const std::string addr = "127.0.0.1:" + std::to_string(free_port());
  const std::vector<std::string> server_argv = {VLMHRL_SERVER_BIN,
                                                "--listen",
                                                addr,
                                                "--metrics-listen",
                                                "",
                                                "--db",
                                                (dir / "db").string(),
                                                "--checkpoint-dir",
                                                (dir / "ck").string(),
                                                "--policy",
                                                "flamingo",
                                                "--log-level",
                                                "warn"};
  pid_t server = spawn(server_argv, dir / "server1.log");
  ASSERT_GT(server, 0);
  ASSERT_TRUE(wait_ready(addr, 20000)) << slurp(dir / "server1.log.err");

  const int kAgents = 2, kEpisodes = 12;
  std::vector<pid_t> agents;
  for (int a = 0; a < kAgents; ++a) {
    agents.push_back(spawn({VLMHRL_AGENT_BIN,
                            "--server",
                            addr,
                            "--level",
                            "DiscoverHiddenBallBlueBoxR2",
                            "--episodes",
                            std::to_string(kEpisodes),
                            "--concurrency",
                            "2",
                            "--seed",
                            std::to_string(100 * a),
                            "--run-id",
                            "agent-" + std::to_string(a),
                            "--ack-log",
                            (dir / ("ack" + std::to_string(a))).string(),
                            "--retry-s",
                            "30",
                            "--timeout-ms",
                            "5000",
                            "--quiet"},
                           dir / ("agent" + std::to_string(a) + ".out")));
    ASSERT_GT(agents.back(), 0);
  }
  // Kill the server once both agents have had reports acknowledged.
  const auto t0 = Clock::now();
  while ((count_lines(dir / "ack0") < 3 || count_lines(dir / "ack1") < 3) &&
         Clock::now() - t0 < std::chrono::seconds(20)) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  const std::size_t acked_before = count_lines(dir / "ack0") + count_lines(dir / "ack1");
  ASSERT_GE(acked_before, 6U) << "the agents made no progress before the kill";
  ASSERT_EQ(kill(server, SIGKILL), 0);
  EXPECT_EQ(wait_exit(server, 5000), 128 + SIGKILL);
  std::this_thread::sleep_for(std::chrono::milliseconds(700));  // agents see UNAVAILABLE
  server = spawn(server_argv, dir / "server2.log");
  ASSERT_GT(server, 0);
  ASSERT_TRUE(wait_ready(addr, 20000)) << slurp(dir / "server2.log.err");

  unsigned long retries = 0;
  for (int a = 0; a < kAgents; ++a) {
    const int code = wait_exit(agents[static_cast<size_t>(a)], 40000);
    if (code == -1) kill(agents[static_cast<size_t>(a)], SIGKILL);
    const std::string out = slurp(dir / ("agent" + std::to_string(a) + ".out"));
    EXPECT_EQ(code, 0) << out << slurp(dir / ("agent" + std::to_string(a) + ".out.err"));
    EXPECT_NE(out.find("episodes " + std::to_string(kEpisodes) + " "), std::string::npos) << out;
    EXPECT_NE(out.find("errors 0"), std::string::npos) << out;
    const auto at = out.find(" retries ");
    if (at != std::string::npos) retries += std::stoul(out.substr(at + 9));
  }
  EXPECT_GT(retries, 0U) << "the agents never saw the outage";
  ASSERT_EQ(kill(server, SIGTERM), 0);
  EXPECT_EQ(wait_exit(server, 15000), 0) << "graceful stop after the run";
  const std::size_t acked_total = count_lines(dir / "ack0") + count_lines(dir / "ack1");
  EXPECT_GT(acked_total, acked_before) << "reports were acknowledged after the restart too";

  // Every acknowledged (run, episode, seq) is stored, exactly once.
  vlmhrl::server::Store store((dir / "db").string());
  std::map<std::pair<std::string, std::string>, std::set<unsigned>> acked;
  for (int a = 0; a < kAgents; ++a) {
    std::ifstream in(dir / ("ack" + std::to_string(a)));
    std::string run, episode;
    unsigned seq = 0;
    while (in >> run >> episode >> seq) acked[{run, episode}].insert(seq);
  }
  std::size_t checked = 0;
  for (const auto& [key, seqs] : acked) {
    const auto stored = store.episode_reports(key.first, key.second);
    EXPECT_GE(stored.size(), *seqs.rbegin() + 1) << key.first << " " << key.second;
    EXPECT_EQ(stored.size(), seqs.size())
        << key.first << " " << key.second << ": every stored report was acknowledged once";
    checked += seqs.size();
  }
  EXPECT_EQ(checked, acked_total) << "no report was acknowledged twice";
  EXPECT_EQ(store.count_reports(), acked_total);
  EXPECT_EQ(acked.size(), static_cast<size_t>(kAgents * kEpisodes));
  fs::remove_all(dir);
}

#ifdef VLMHRL_HAVE_SKILLS
// vlmhrl-agent --skills server: every primitive action comes from the server's skills over
// RunSkill (untrained networks here: skills/pretrained/ ships none yet, so they mostly fail
// their subgoals, and the episodes run to the step limit).
TEST(AgentServerSkills, EpisodesRunThroughRunSkill) {
  std::random_device rd;
  const fs::path dir =
      fs::temp_directory_path() / ("vlmhrl-skills-" + std::to_string(rd()) + std::to_string(rd()));
  fs::create_directories(dir / "skills");
  for (const auto skill : {vlmhrl::env::Skill::GoTo, vlmhrl::env::Skill::PassDoor}) {
    vlmhrl::skills::ACModel model(3);
    vlmhrl::skills::Vocab vocab;
    vlmhrl::skills::save_checkpoint(
        dir / "skills" / (std::string(vlmhrl::env::skill_name(skill)) + ".safetensors"), model,
        vocab, {{"skill", std::string(vlmhrl::env::skill_name(skill))}});
  }
  const std::string addr = "127.0.0.1:" + std::to_string(free_port());
  pid_t server = spawn({VLMHRL_SERVER_BIN, "--listen", addr, "--metrics-listen", "", "--db",
                        (dir / "db").string(), "--checkpoint-dir", (dir / "ck").string(),
                        "--skills-dir", (dir / "skills").string(), "--log-level", "warn"},
                       dir / "server.log");
  ASSERT_GT(server, 0);
  ASSERT_TRUE(wait_ready(addr, 20000)) << slurp(dir / "server.log.err");
  vlmhrl::client::ClientOptions o;
  o.target = addr;
  vlmhrl::client::Client c(o);
  vlmhrl::v1::ServerInfo info;
  ASSERT_TRUE(c.info(&info).ok());
  EXPECT_EQ(info.skills_size(), 2);
  pid_t agent = spawn({VLMHRL_AGENT_BIN, "--server", addr, "--level", "GoToBallNeighborOpenRoomR2",
                       "--episodes", "2", "--concurrency", "2", "--skills", "server", "--quiet"},
                      dir / "agent.out");
  ASSERT_GT(agent, 0);
  const int code = wait_exit(agent, 60000);
  if (code == -1) kill(agent, SIGKILL);
  const std::string out = slurp(dir / "agent.out");
  EXPECT_EQ(code, 0) << out << slurp(dir / "agent.out.err");
  EXPECT_NE(out.find("episodes 2 "), std::string::npos) << out;
  EXPECT_NE(out.find("errors 0"), std::string::npos) << out;
  // A level whose skills the server does not serve is refused before any episode.
  pid_t refused =
      spawn({VLMHRL_AGENT_BIN, "--server", addr, "--level", "DiscoverHiddenBallBlueBoxR2",
             "--episodes", "2", "--skills", "server", "--quiet"},
            dir / "refused.out");
  ASSERT_GT(refused, 0);
  EXPECT_EQ(wait_exit(refused, 60000), 2);
  const std::string err = slurp(dir / "refused.out.err");
  EXPECT_NE(err.find("serves no OpenBox skill"), std::string::npos) << err;
  EXPECT_EQ(slurp(dir / "refused.out").find("episodes "), std::string::npos);
  kill(server, SIGTERM);
  EXPECT_EQ(wait_exit(server, 15000), 0);
  fs::remove_all(dir);
}
#endif

#else

TEST(AgentRestart, NeedsTheServerAndAgentBinaries) {
  GTEST_SKIP() << "vlmhrl-agent is not built (no agent/ module)";
}

#endif

}  // namespace
