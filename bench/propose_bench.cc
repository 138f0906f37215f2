// vlmhrl-bench-propose: ProposeSubgoal latency against a running server, cold and warm.
//   vlmhrl-bench-propose --server ADDR --level NAME --concurrency K --rounds R --subgoals N
// K callers each play R rounds; a round sends one cold request (a new episode id with the
// whole N-subgoal history, nothing cached) and then walks one episode through seq 0..N as an
// agent does (the request at seq N extends the cached state of seq N-1 by one subgoal). The
// histories are real ones (oracle skills), from different episodes. Prints p50/p99 of the
// cold, the warm (seq N) and all requests, and the proposals per second.
// vlmhrl-bench-serve starts its own server and replays whole episodes under load instead.
#include <grpcpp/grpcpp.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <mutex>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "vlmhrl/agent/skill_executor.h"
#include "vlmhrl/client/client.h"
#include "vlmhrl/env/levels.h"
#include "vlmhrl/robot/records.h"
#include "vlmhrl/robot/stats.h"

namespace {

using namespace vlmhrl;
using Clock = std::chrono::steady_clock;

struct Options {
  std::string server = "127.0.0.1:50051";
  std::string level = "MoveToNeighborClosedRoomR2";
  std::string task;  // default: the level
  std::string history = "abstract";
  int concurrency = 1, rounds = 10, subgoals = 8;
  std::uint64_t seed = 1;
  bool greedy = false;
  bool tls = false;
  std::string ca_file, cert_file, key_file;
  int timeout_ms = 10000;
};

using robot::percentile;

// A real history of `n` finished subgoals (oracle skills, subgoals in a fixed rotation),
// from the first seed at or after `seed` whose episode lasts that long; `seed` becomes it.
v1::History bench_history(const env::Level& level, std::uint64_t& seed, int n) {
  for (std::uint64_t sd = seed; sd < seed + 1000; ++sd) {
    env::Env e;
    level.reset(e, sd);
    v1::History h;
    h.set_goal(e.mission());
    uint8_t obs0[agent::kObservationBytes];
    e.observe(obs0);
    *h.mutable_initial_observation() = robot::symbolic_observation(obs0, e.agent_dir());
    auto oracle = agent::make_skill_executor("oracle");
    const auto& set = level.subgoals();
    int previous = -1;
    bool ended = false;
    for (int k = 0; k < n && !ended; ++k) {
      // Mostly subgoals that do not finish the mission: the last of the set first.
      const env::Subgoal& sg = set[static_cast<size_t>((k * 7 + 1) % set.size())];
      const int start_step = e.step_count();
      const agent::SubgoalRun run = agent::run_subgoal(e, sg, previous, *oracle, 16);
      previous = sg.id;
      ended = run.episode_done;
      *h.add_subgoals() = robot::subgoal_record(static_cast<std::uint32_t>(k), sg, run, start_step,
                                                e.step_count(), e.agent_dir());
    }
    if (h.subgoals_size() == n && !ended) {
      seed = sd;
      return h;
    }
  }
  throw std::runtime_error("bench: no episode of " + std::string(level.name()) + " lasts " +
                           std::to_string(n) + " subgoals");
}

// Latency of ProposeSubgoal with an n-subgoal history, K concurrent callers:
//   cold: every request a new episode id (nothing cached: the whole history is computed);
//   warm: each round walks one episode through seq 0..n as an agent does, and the request
//         at seq n extends the cached state of seq n-1 by one subgoal.
int run_bench(const Options& o, client::Client& client, const env::Level& level) {
  const int n = o.subgoals;
  const std::string run_id = "bench-run";
  v1::Task task;
  task.set_name(o.task.empty() ? o.level : o.task);
  const v1::HistoryMode mode =
      o.history == "full" ? v1::HISTORY_MODE_FULL : v1::HISTORY_MODE_ABSTRACT;
  // One history per (caller, round), from different episodes: no request can reuse a state
  // cached for another.
  std::vector<std::vector<v1::History>> histories(static_cast<size_t>(o.concurrency));
  std::uint64_t next_seed = o.seed;
  for (int k = 0; k < o.concurrency; ++k) {
    for (int round = 0; round <= o.rounds; ++round) {
      histories[k].push_back(bench_history(level, next_seed, n));
      ++next_seed;
    }
  }
  std::vector<double> cold, warm, all;
  std::mutex mu;
  std::atomic<int> failures{0};
  auto request = [&](const v1::History& full, int seq, const std::string& episode) {
    v1::ProposeSubgoalRequest req;
    req.set_episode_id(episode);
    req.set_run_id(run_id);
    req.set_subgoal_seq(static_cast<std::uint32_t>(seq));
    *req.mutable_task() = task;
    *req.mutable_history()->mutable_initial_observation() = full.initial_observation();
    req.mutable_history()->set_goal(full.goal());
    for (int i = 0; i < seq; ++i) *req.mutable_history()->add_subgoals() = full.subgoals(i);
    req.set_history_mode(mode);
    req.set_greedy(o.greedy);
    req.set_training_enabled(false);
    return req;
  };
  auto call = [&](const v1::ProposeSubgoalRequest& req) {
    v1::ProposeSubgoalResponse resp;
    const auto t0 = Clock::now();
    const grpc::Status st = client.propose(req, &resp);
    const double ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
    if (!st.ok()) {
      if (failures++ == 0) std::fprintf(stderr, "bench: %s\n", st.error_message().c_str());
      return -1.0;
    }
    return ms;
  };
  // Warm-up: one cold request per thread's history.
  for (int k = 0; k < o.concurrency; ++k)
    call(request(histories[k][o.rounds], n, "warmup-" + std::to_string(k)));
  const auto t0 = Clock::now();
  std::atomic<std::uint64_t> calls{0};
  std::vector<std::thread> threads;
  for (int k = 0; k < o.concurrency; ++k) {
    threads.emplace_back([&, k] {
      std::vector<double> c, w, a;
      for (int round = 0; round < o.rounds; ++round) {
        const std::string id = "bench-" + std::to_string(k) + "-" + std::to_string(round);
        const v1::History& h = histories[k][round];
        const double ms = call(request(h, n, id + "-cold"));
        if (ms >= 0) c.push_back(ms), a.push_back(ms);
        for (int seq = 0; seq <= n; ++seq) {
          const double m = call(request(h, seq, id + "-warm"));
          if (m < 0) continue;
          a.push_back(m);
          if (seq == n) w.push_back(m);
        }
        calls += static_cast<std::uint64_t>(n + 2);
      }
      std::lock_guard lock(mu);
      cold.insert(cold.end(), c.begin(), c.end());
      warm.insert(warm.end(), w.begin(), w.end());
      all.insert(all.end(), a.begin(), a.end());
    });
  }
  for (auto& t : threads) t.join();
  const double wall = std::chrono::duration<double>(Clock::now() - t0).count();
  std::printf(
      "bench %s history, %d subgoals, concurrency %d: cold p50 %.2f ms p99 %.2f ms (%zu) | "
      "warm p50 %.2f ms p99 %.2f ms (%zu) | all p50 %.2f p99 %.2f | %.1f proposals/s | "
      "failures %d\n",
      o.history.c_str(), n, o.concurrency, percentile(cold, 0.5), percentile(cold, 0.99),
      cold.size(), percentile(warm, 0.5), percentile(warm, 0.99), warm.size(), percentile(all, 0.5),
      percentile(all, 0.99), static_cast<double>(all.size()) / wall, failures.load());
  return failures.load() == 0 ? 0 : 1;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"vlmhrl-bench-propose: ProposeSubgoal latency against a running server"};
  Options o;
  app.add_option("--server", o.server, "server address host:port")->capture_default_str();
  app.add_option("--level", o.level, "level whose episodes give the histories")
      ->capture_default_str();
  app.add_option("--task", o.task, "server task (default: the level's name)");
  app.add_option("--history", o.history, "abstract | full")->capture_default_str();
  app.add_option("--concurrency", o.concurrency, "concurrent callers")->capture_default_str();
  app.add_option("--rounds", o.rounds, "rounds per caller")->capture_default_str();
  app.add_option("--subgoals", o.subgoals, "history length N")->capture_default_str();
  app.add_option("--seed", o.seed, "first env seed of the histories")->capture_default_str();
  app.add_flag("--greedy", o.greedy, "ask for the most probable subgoal");
  app.add_flag("--tls", o.tls, "connect with TLS");
  app.add_option("--ca", o.ca_file, "PEM roots that verify the server");
  app.add_option("--cert", o.cert_file, "PEM client certificate");
  app.add_option("--key", o.key_file, "PEM key of --cert");
  app.add_option("--timeout-ms", o.timeout_ms, "deadline of each call")->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  try {
    if (o.concurrency < 1 || o.rounds < 1 || o.subgoals < 1)
      throw std::invalid_argument("--concurrency, --rounds and --subgoals must be >= 1");
    client::ClientOptions co;
    co.target = o.server;
    co.timeout = std::chrono::milliseconds(o.timeout_ms);
    co.tls = o.tls;
    co.ca_file = o.ca_file;
    co.cert_file = o.cert_file;
    co.key_file = o.key_file;
    client::Client cl(co);
    const auto level = env::make_level(o.level);
    return run_bench(o, cl, *level);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "vlmhrl-bench-propose: %s\n", e.what());
    return 2;
  }
}
