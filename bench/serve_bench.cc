// vlmhrl-bench-serve: the real server under the load of many robots.
//   vlmhrl-bench-serve [--agents 64] [--seconds 30] [--warmup-s 5] [--server PATH]
//                      [--level L] [--history abstract|full] [-- extra server flags]
//
// Starts `vlmhrl-server` (the Flamingo policy, the defaults unless extra flags follow `--`)
// on a free loopback port with a fresh database, then drives it over gRPC with --agents
// threads, each an agent playing episodes one after another: ProposeSubgoal with the whole
// history before every subgoal and ReportSubgoalResult after it, so the episodes of all the
// agents interleave at the server. The episodes are real ones of the level (4-8 subgoals,
// recorded once at start with the oracle skills), replayed under fresh episode ids, so the
// load generator spends its CPU on gRPC alone.
//
// Prints, for the measured seconds: proposals per second, p50/p99/max latency of each RPC
// (the first proposal of an episode apart from the later ones, which the per-episode cache
// can serve), errors by status code, the cache hit ratio (of all proposals, and of the later
// ones: a first proposal can never hit) and the server's peak resident memory.
#include <arpa/inet.h>
#include <grpcpp/grpcpp.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "bench_util.h"
#include "vlmhrl/agent/host.h"
#include "vlmhrl/agent/skill_executor.h"
#include "vlmhrl/client/client.h"
#include "vlmhrl/env/levels.h"
#include "vlmhrl/env/subgoals.h"
#include "vlmhrl/robot/records.h"

namespace {

using namespace vlmhrl;
using Clock = std::chrono::steady_clock;
namespace fs = std::filesystem;

struct Options {
  int agents = 64;
  double seconds = 30.0;
  double warmup_s = 5.0;
  std::string server;  // default: vlmhrl-server next to this build's bench/
  std::string level = "DiscoverHiddenBallBlueBoxR2";
  std::string history = "abstract";
  int pool = 256;  // recorded episodes
  std::uint64_t seed = 1;
  std::vector<std::string> server_args;
};

// ---------------------------------------------------------------------------------------
// The server process

class ServerProcess {
 public:
  ServerProcess(const std::string& binary, const std::vector<std::string>& args,
                const fs::path& log) {
    pid_ = fork();
    if (pid_ < 0) throw std::runtime_error("fork failed");
    if (pid_ == 0) {
      std::FILE* out = std::fopen(log.c_str(), "w");
      if (out) {
        dup2(fileno(out), STDOUT_FILENO);
        dup2(fileno(out), STDERR_FILENO);
      }
      std::vector<char*> argv;
      argv.push_back(const_cast<char*>(binary.c_str()));
      for (const std::string& a : args) argv.push_back(const_cast<char*>(a.c_str()));
      argv.push_back(nullptr);
      execv(binary.c_str(), argv.data());
      std::perror("execv");
      _exit(127);
    }
    sampler_ = std::thread([this] {
      while (!stop_sampling_) {
        peak_rss_kib_ = std::max(peak_rss_kib_.load(), status_kib("VmRSS:"));
        std::this_thread::sleep_for(std::chrono::milliseconds(100));
      }
    });
  }
  ~ServerProcess() { stop(); }

  // A field of /proc/<pid>/status in KiB (0 when gone).
  std::uint64_t status_kib(const std::string& field) const {
    std::ifstream in("/proc/" + std::to_string(pid_) + "/status");
    for (std::string line; std::getline(in, line);) {
      if (line.rfind(field, 0) == 0) return std::stoull(line.substr(field.size()));
    }
    return 0;
  }
  std::uint64_t peak_rss_kib() const {
    return std::max(peak_rss_kib_.load(), status_kib("VmHWM:"));
  }
  bool alive() const { return waitpid(pid_, nullptr, WNOHANG) == 0; }
  void stop() {
    if (pid_ <= 0) return;
    stop_sampling_ = true;
    if (sampler_.joinable()) sampler_.join();
    kill(pid_, SIGTERM);
    waitpid(pid_, nullptr, 0);
    pid_ = -1;
  }

 private:
  pid_t pid_ = -1;
  std::thread sampler_;
  std::atomic<bool> stop_sampling_{false};
  std::atomic<std::uint64_t> peak_rss_kib_{0};
};

int free_port() {
  // Bind port 0, read the port, release it: the server binds it next.
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t len = sizeof addr;
  if (fd < 0 || bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0 ||
      getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &len) != 0) {
    throw std::runtime_error("cannot find a free loopback port");
  }
  close(fd);
  return ntohs(addr.sin_port);
}

// ---------------------------------------------------------------------------------------
// Recorded episodes

struct Episode {
  v1::History history;  // every subgoal it will report
  double episode_return = 0.0;
  bool done = false;  // the mission ended with its last subgoal
};

// Episodes of 4-8 subgoals: random subgoals run by the oracle until the drawn count or the
// mission's end (kept only when that leaves at least 4).
std::vector<Episode> record_episodes(const env::Level& level, int count, std::uint64_t seed) {
  std::vector<Episode> out;
  std::mt19937_64 rng(seed);
  auto oracle = agent::make_skill_executor("oracle");
  const auto& set = level.subgoals();
  for (std::uint64_t sd = seed; static_cast<int>(out.size()) < count; ++sd) {
    env::Env e;
    level.reset(e, sd);
    Episode ep;
    ep.history.set_goal(e.mission());
    uint8_t obs0[agent::kObservationBytes];
    e.observe(obs0);
    *ep.history.mutable_initial_observation() = robot::symbolic_observation(obs0, e.agent_dir());
    const int n = 4 + static_cast<int>(rng() % 5);
    int previous = -1;
    for (int k = 0; k < n && !ep.done; ++k) {
      const env::Subgoal& sg = set[rng() % set.size()];
      const int start_step = e.step_count();
      const agent::SubgoalRun run = agent::run_subgoal(e, sg, previous, *oracle, 16);
      previous = sg.id;
      *ep.history.add_subgoals() = robot::subgoal_record(static_cast<std::uint32_t>(k), sg, run,
                                                         start_step, e.step_count(), e.agent_dir());
      ep.episode_return += run.last_reward;
      ep.done = run.episode_done;
    }
    if (ep.history.subgoals_size() >= 4) out.push_back(std::move(ep));
  }
  return out;
}

// ---------------------------------------------------------------------------------------
// The agents

struct Samples {
  std::vector<double> first_ms, later_ms, report_ms;  // proposals at seq 0 / seq > 0; reports
  std::uint64_t proposals = 0, hits = 0, later = 0, later_hits = 0;
  std::map<std::string, std::uint64_t> errors;  // status code name -> count
  void merge(const Samples& o) {
    first_ms.insert(first_ms.end(), o.first_ms.begin(), o.first_ms.end());
    later_ms.insert(later_ms.end(), o.later_ms.begin(), o.later_ms.end());
    report_ms.insert(report_ms.end(), o.report_ms.begin(), o.report_ms.end());
    proposals += o.proposals;
    hits += o.hits;
    later += o.later;
    later_hits += o.later_hits;
    for (const auto& [k, v] : o.errors) errors[k] += v;
  }
};

// Plays recorded episodes under fresh ids until `stop`; records only while `measuring`.
void run_agent(int index, const std::vector<Episode>& pool, const v1::Task& task,
               v1::HistoryMode mode, client::Client& client, const std::atomic<bool>& measuring,
               const std::atomic<bool>& stop, Samples& out) {
  const std::string run_id = "bench-" + std::to_string(getpid()) + "-" + std::to_string(index);
  for (std::uint64_t k = 0; !stop; ++k) {
    const Episode& ep = pool[(static_cast<std::size_t>(index) + k * 7919) % pool.size()];
    const std::string episode_id = "ep-" + std::to_string(k);
    const int n = ep.history.subgoals_size();
    for (int seq = 0; seq < n && !stop; ++seq) {
      v1::ProposeSubgoalRequest req;
      req.set_episode_id(episode_id);
      req.set_run_id(run_id);
      req.set_subgoal_seq(static_cast<std::uint32_t>(seq));
      *req.mutable_task() = task;
      req.mutable_history()->set_goal(ep.history.goal());
      *req.mutable_history()->mutable_initial_observation() = ep.history.initial_observation();
      for (int i = 0; i < seq; ++i) *req.mutable_history()->add_subgoals() = ep.history.subgoals(i);
      req.set_history_mode(mode);
      req.set_training_enabled(false);
      v1::ProposeSubgoalResponse resp;
      const bool record = measuring.load();
      auto t0 = Clock::now();
      grpc::Status st = client.propose(req, &resp);
      double ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
      if (!st.ok()) {
        if (record)
          ++out.errors[std::string("ProposeSubgoal ") + client::status_code_name(st.error_code())];
        break;  // the episode ends, as an agent's would
      }
      if (record) {
        (seq == 0 ? out.first_ms : out.later_ms).push_back(ms);
        ++out.proposals;
        out.hits += resp.cache_hit() ? 1 : 0;
        if (seq > 0) {
          ++out.later;
          out.later_hits += resp.cache_hit() ? 1 : 0;
        }
      }
      v1::ReportSubgoalResultRequest rep;
      rep.set_episode_id(episode_id);
      rep.set_run_id(run_id);
      *rep.mutable_record() = ep.history.subgoals(seq);
      rep.mutable_record()->set_policy_version(resp.policy_version());
      rep.mutable_record()->set_log_prob(resp.log_prob());
      if (seq == 0) {
        *rep.mutable_start()->mutable_task() = task;
        rep.mutable_start()->set_goal(ep.history.goal());
        *rep.mutable_start()->mutable_initial_observation() = ep.history.initial_observation();
        rep.mutable_start()->set_history_mode(mode);
      }
      const bool last = seq + 1 == n;
      rep.set_episode_done(last);
      rep.set_episode_return(last ? ep.episode_return : 0.0);
      rep.set_training_enabled(false);
      v1::ReportSubgoalResultResponse ack;
      t0 = Clock::now();
      st = client.report(rep, &ack);
      ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
      if (!st.ok()) {
        if (record)
          ++out.errors[std::string("ReportSubgoalResult ") +
                       client::status_code_name(st.error_code())];
        break;
      }
      if (record) out.report_ms.push_back(ms);
    }
  }
}

double quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const auto i = static_cast<std::size_t>(q * static_cast<double>(v.size() - 1) + 0.5);
  return v[std::min(i, v.size() - 1)];
}

void print_latency(const char* name, const std::vector<double>& v) {
  std::vector<double> all = v;
  std::printf("%-28s %8zu calls  p50 %8.2f ms  p99 %8.2f ms  max %8.2f ms\n", name, v.size(),
              quantile(all, 0.5), quantile(all, 0.99),
              all.empty() ? 0.0 : *std::max_element(all.begin(), all.end()));
}

fs::path default_server_binary() {
  const fs::path self = fs::read_symlink("/proc/self/exe");
  return self.parent_path().parent_path() / "server" / "vlmhrl-server";
}

}  // namespace

int main(int argc, char** argv) {
  Options o;
  CLI::App app{"vlmhrl-bench-serve: the real server under many concurrent agents"};
  app.add_option("--agents", o.agents, "concurrent agents")->capture_default_str();
  app.add_option("--seconds", o.seconds, "measured seconds")->capture_default_str();
  app.add_option("--warmup-s", o.warmup_s, "seconds of load before measuring")
      ->capture_default_str();
  app.add_option("--server", o.server, "vlmhrl-server binary (default: this build's)");
  app.add_option("--level", o.level, "level whose episodes are replayed")->capture_default_str();
  app.add_option("--history", o.history, "abstract or full")->capture_default_str();
  app.add_option("--pool", o.pool, "recorded episodes to replay")->capture_default_str();
  app.add_option("--seed", o.seed, "seed of the recorded episodes")->capture_default_str();
  app.add_option("server_args", o.server_args, "extra vlmhrl-server flags (after --)");
  CLI11_PARSE(app, argc, argv);
  if (o.history != "abstract" && o.history != "full") {
    std::fprintf(stderr, "--history: \"%s\" is not abstract or full\n", o.history.c_str());
    return 2;
  }
  const std::string binary = o.server.empty() ? default_server_binary().string() : o.server;
  if (!fs::exists(binary)) {
    std::fprintf(stderr, "--server: no server binary at %s\n", binary.c_str());
    return 2;
  }

  const auto level = env::make_level(o.level);
  const std::vector<Episode> pool = record_episodes(*level, o.pool, o.seed);

  const fs::path dir =
      fs::temp_directory_path() / ("vlmhrl-bench-serve-" + std::to_string(getpid()));
  fs::create_directories(dir);
  const int port = free_port();
  const std::string address = "127.0.0.1:" + std::to_string(port);
  std::vector<std::string> args = {"--listen",
                                   address,
                                   "--metrics-listen",
                                   "",
                                   "--db",
                                   (dir / "bench.db").string(),
                                   "--checkpoint-dir",
                                   (dir / "checkpoints").string(),
                                   "--log-level",
                                   "warn"};
  args.insert(args.end(), o.server_args.begin(), o.server_args.end());
  ServerProcess server(binary, args, dir / "server.log");

  client::ClientOptions copts;
  copts.target = address;
  copts.timeout = std::chrono::milliseconds(30'000);
  client::Client probe(copts);
  const auto started = Clock::now();
  for (;;) {
    client::Health h = client::Health::kUnknown;
    if (probe.health("vlmhrl.v1.SubgoalService", &h).ok() && h == client::Health::kServing) break;
    if (!server.alive() || Clock::now() - started > std::chrono::seconds(120)) {
      std::fprintf(stderr, "the server did not become ready; its log: %s\n",
                   (dir / "server.log").c_str());
      return 1;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  const double ready_s = std::chrono::duration<double>(Clock::now() - started).count();

  v1::Task task;
  task.set_name(o.level);
  const v1::HistoryMode mode =
      o.history == "full" ? v1::HISTORY_MODE_FULL : v1::HISTORY_MODE_ABSTRACT;
  // One channel per agent, as separate robots would have.
  std::vector<std::unique_ptr<client::Client>> clients;
  for (int i = 0; i < o.agents; ++i) clients.push_back(std::make_unique<client::Client>(copts));
  std::vector<Samples> samples(static_cast<std::size_t>(o.agents));
  std::atomic<bool> measuring{false}, stop{false};
  std::vector<std::thread> threads;
  for (int i = 0; i < o.agents; ++i) {
    threads.emplace_back([&, i] {
      run_agent(i, pool, task, mode, *clients[static_cast<std::size_t>(i)], measuring, stop,
                samples[static_cast<std::size_t>(i)]);
    });
  }
  std::this_thread::sleep_for(std::chrono::duration<double>(o.warmup_s));
  const double cpu0 = bench::cpu_seconds();
  const auto t0 = Clock::now();
  measuring = true;
  std::this_thread::sleep_for(std::chrono::duration<double>(o.seconds));
  measuring = false;
  const double wall = std::chrono::duration<double>(Clock::now() - t0).count();
  const double client_cpu = bench::cpu_seconds() - cpu0;
  stop = true;
  for (auto& t : threads) t.join();
  const std::uint64_t peak_kib = server.peak_rss_kib();
  server.stop();

  Samples total;
  for (const Samples& s : samples) total.merge(s);
  std::printf(
      "vlmhrl-bench-serve: %s, %s history, %d agents, %.1f s measured after %.1f s "
      "of warm-up (server ready in %.1f s)\n",
      o.level.c_str(), o.history.c_str(), o.agents, wall, o.warmup_s, ready_s);
  std::printf("cpu: %s; load generator used %.2f CPU-s per second\n", agent::cpu_model().c_str(),
              client_cpu / wall);
  std::printf("proposals/s %.1f  reports/s %.1f\n", static_cast<double>(total.proposals) / wall,
              static_cast<double>(total.report_ms.size()) / wall);
  print_latency("ProposeSubgoal (all)", [&] {
    std::vector<double> v = total.first_ms;
    v.insert(v.end(), total.later_ms.begin(), total.later_ms.end());
    return v;
  }());
  print_latency("ProposeSubgoal (first)", total.first_ms);
  print_latency("ProposeSubgoal (later)", total.later_ms);
  print_latency("ReportSubgoalResult", total.report_ms);
  std::uint64_t errors = 0;
  for (const auto& [k, v] : total.errors) errors += v;
  std::printf("errors %llu", static_cast<unsigned long long>(errors));
  for (const auto& [k, v] : total.errors) {
    std::printf("  %s %llu", k.c_str(), static_cast<unsigned long long>(v));
  }
  std::printf("\n");
  std::printf("cache hit ratio %.3f of all proposals, %.3f of later proposals\n",
              total.proposals ? static_cast<double>(total.hits) / total.proposals : 0.0,
              total.later ? static_cast<double>(total.later_hits) / total.later : 0.0);
  std::printf("server peak RSS %.1f MiB\n", static_cast<double>(peak_kib) / 1024.0);
  fs::remove_all(dir);
  return errors == 0 ? 0 : 1;
}
