// vlmhrl-agent: a simulated robot that runs BabyAI episodes against a vlmhrl server.
//   vlmhrl-agent --server ADDR --level NAME --episodes N --concurrency K [--record ep.gif]
//
// Each of K threads runs episodes of the level with its own environment. The agent keeps
// the episode's history itself (goal, first observation, every finished subgoal with its
// post-action observations, status and reward) and sends it whole with ProposeSubgoal at
// every subgoal boundary; it then runs the proposed subgoal's skill locally and reports the
// result with ReportSubgoalResult (the first report carries the EpisodeStart).
//
// Skills: "oracle" (default), the env's privileged expert planner acting on the subgoal's
// instruction, run locally (an upper bound, not the paper's setting); "pretrained", the
// trained skill networks of --skills-dir run locally; or "server", every primitive action
// from the server's trained skills through a RunSkill stream per episode. Either
// way the step budget per subgoal is 16 and the oracle Psi decides success, as in the
// trainer (agent::run_subgoal).
//
// Failures: UNAVAILABLE, DEADLINE_EXCEEDED and RESOURCE_EXHAUSTED are retried with backoff
// for up to --retry-s seconds (reports are idempotent per (run_id, episode_id, subgoal_seq),
// so a retry never double-counts); any other error ends the episode (counted as an error).
// --ack-log FILE appends "run_id episode_id subgoal_seq" for every acknowledged report.
//
// The episode loop is episode.cc, the retry policy and the RunSkill executor are in
// client/robot/; the latency benchmark against a running server is vlmhrl-bench-propose.
//
// Prints one line per episode on stderr and a summary on stdout:
//   episodes N success_rate S mean_return R return_std D mean_subgoals M errors E ...
#include <grpcpp/grpcpp.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <random>
#include <stdexcept>
#include <thread>

#include "episode.h"
#include "vlmhrl/agent/env_api.h"
#include "vlmhrl/agent/pretrained_skills.h"
#include "vlmhrl/robot/retry.h"
#include "vlmhrl/robot/stats.h"

namespace {

using namespace vlmhrl;
using namespace vlmhrl::robot_tool;
using Clock = std::chrono::steady_clock;

std::string random_run_id() {
  std::random_device rd;
  char buf[32];
  std::snprintf(buf, sizeof buf, "run-%08x%08x", rd(), rd());
  return buf;
}

using robot::percentile;

int run(const Options& o) {
  if (o.episodes < 0 || o.concurrency < 1) {
    throw std::invalid_argument("--episodes must be >= 0 and --concurrency >= 1");
  }
  if (o.skills != "oracle" && o.skills != "server" && o.skills != "pretrained") {
    throw std::invalid_argument("--skills: expected oracle, pretrained or server");
  }
  if (o.history != "abstract" && o.history != "full") {
    throw std::invalid_argument("--history: expected abstract or full");
  }
  const auto level = agent::make_level(o.level);
  client::ClientOptions co;
  co.target = o.server;
  co.timeout = std::chrono::milliseconds(o.timeout_ms);
  // Reconnect quickly after a server restart.
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(co.max_receive_message_bytes);
  args.SetMaxSendMessageSize(co.max_send_message_bytes);
  args.SetInt(GRPC_ARG_INITIAL_RECONNECT_BACKOFF_MS, 100);
  args.SetInt(GRPC_ARG_MIN_RECONNECT_BACKOFF_MS, 100);
  args.SetInt(GRPC_ARG_MAX_RECONNECT_BACKOFF_MS, 1000);
  co.tls = o.tls;
  co.ca_file = o.ca_file;
  co.cert_file = o.cert_file;
  co.key_file = o.key_file;
  auto channel = grpc::CreateCustomChannel(o.server, client::channel_credentials(co), args);
  client::Client cl(co, channel);
  auto stub = v1::SubgoalService::NewStub(channel);

  Shared s{o,  cl, stub.get(), *level, o.run_id.empty() ? random_run_id() : o.run_id, {}, {},
           {}, {}, {},         {}};
  s.task.set_name(o.task.empty() ? o.level : o.task);
  s.mode = o.history == "full" ? v1::HISTORY_MODE_FULL : v1::HISTORY_MODE_ABSTRACT;
  s.format = robot::ObservationFormat::parse(o.observations, o.image_size);
  if (!o.ack_log.empty()) s.ack.open(o.ack_log, std::ios::app);
  if (o.skills == "pretrained") {
#ifdef VLMHRL_HAVE_SKILLS
    s.library = agent::load_skill_library(o.skills_dir);
    agent::PretrainedSkillExecutor(s.library).check_serves(level->subgoals());
#else
    throw std::invalid_argument("--skills pretrained: this build has no skills module");
#endif
  }

  // The task's subgoal set must be the level's, in order (ids index both).
  v1::ServerInfo info;
  grpc::Status st = robot::with_retries(o.retry_s, s.retries, [&](int*) { return cl.info(&info); });
  if (!st.ok()) throw std::runtime_error("GetServerInfo: " + st.error_message());
  const v1::TaskInfo* ti = nullptr;
  for (const auto& t : info.tasks()) {
    if (t.name() == s.task.name()) ti = &t;
  }
  if (!ti) throw std::runtime_error("the server has no task " + s.task.name());
  const auto& set = level->subgoals();
  bool same = ti->subgoals_size() == static_cast<int>(set.size());
  for (int i = 0; same && i < ti->subgoals_size(); ++i)
    same = ti->subgoals(i).text() == set[i].text;
  if (!same) {
    throw std::runtime_error("task " + s.task.name() + ": its subgoal set is not level " + o.level +
                             "'s");
  }
  if (o.skills == "server") {  // refuse at once rather than fail every episode
    for (const agent::Subgoal& sg : set) {
      const std::string_view need = agent::skill_name(sg.skill);
      bool served = false;
      for (const auto& k : info.skills()) served = served || k.name() == need;
      if (!served) {
        throw std::runtime_error("--skills server: the server serves no " + std::string(need) +
                                 " skill, which \"" + sg.text + "\" needs (RunSkill serves " +
                                 std::to_string(info.skills_size()) + " skills)");
      }
    }
  }
  std::fprintf(stderr, "[agent] %s: %d episodes of %s, %d concurrent, %s history, server %s (%s)\n",
               s.run_id.c_str(), o.episodes, o.level.c_str(), o.concurrency, o.history.c_str(),
               o.server.c_str(),
               info.model().preset().empty() ? "no model" : info.model().preset().c_str());

  std::unique_ptr<agent::EpisodeVideo> video;
  if (!o.record.empty()) video = std::make_unique<agent::EpisodeVideo>(o.record, 4.0);

  std::vector<EpisodeResult> results(static_cast<size_t>(o.episodes));
  std::atomic<int> next{0};
  const auto t0 = Clock::now();
  std::vector<std::thread> threads;
  for (int k = 0; k < o.concurrency; ++k) {
    threads.emplace_back([&] {
      for (int i = next++; i < o.episodes; i = next++) {
        EpisodeResult& r = results[static_cast<size_t>(i)];
        try {
          r = run_episode(s, i, i == 0 ? video.get() : nullptr);
        } catch (const std::exception& ex) {
          r.error = true;
          r.error_message = ex.what();
        }
        if (!o.quiet) {
          std::lock_guard lock(s.mu);
          if (r.error) {
            std::fprintf(stderr, "[agent] episode %d: error: %s\n", i, r.error_message.c_str());
          } else {
            std::fprintf(stderr, "[agent] episode %d: return %.3f, %d subgoals, %d frames\n", i,
                         r.ret, r.subgoals, r.frames);
          }
        }
      }
    });
  }
  for (auto& t : threads) t.join();
  const double wall = std::chrono::duration<double>(Clock::now() - t0).count();
  if (video) {
    video->close();
    std::fprintf(stderr, "[agent] recorded episode 0 (%d frames) to %s\n", video->frames(),
                 o.record.c_str());
  }

  int done = 0, errors = 0, successes = 0, truncated = 0;
  double ret = 0.0, ret2 = 0.0, subgoals = 0.0;
  for (const EpisodeResult& r : results) {
    if (r.error) {
      ++errors;
      continue;
    }
    ++done;
    truncated += r.truncated ? 1 : 0;
    ret += r.ret;
    ret2 += r.ret * r.ret;
    subgoals += r.subgoals;
    successes += r.ret > 0.0 ? 1 : 0;
  }
  const double n = std::max(1, done);
  const double return_std = std::sqrt(std::max(0.0, ret2 / n - (ret / n) * (ret / n)));
  std::printf(
      "episodes %d success_rate %.3f mean_return %.4f return_std %.4f mean_subgoals %.2f "
      "truncated %d errors %d | proposals %llu (%.1f/s) propose_ms p50 %.2f p99 %.2f cache_hits "
      "%llu | reports %llu "
      "duplicates %llu retries %llu | policy_version %llu | wall %.1f s\n",
      done, successes / n, ret / n, return_std, subgoals / n, truncated, errors,
      static_cast<unsigned long long>(s.proposals.load()),
      s.proposals.load() / std::max(wall, 1e-9), percentile(s.latencies_ms, 0.5),
      percentile(s.latencies_ms, 0.99), static_cast<unsigned long long>(s.cache_hits.load()),
      static_cast<unsigned long long>(s.reports.load()),
      static_cast<unsigned long long>(s.duplicates.load()),
      static_cast<unsigned long long>(s.retries.load()),
      static_cast<unsigned long long>(s.max_version.load()), wall);
  return errors == 0 ? 0 : 1;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"vlmhrl-agent: simulated BabyAI agents that ask a vlmhrl server for subgoals"};
  Options o;
  app.add_option("--server", o.server, "server address host:port")->capture_default_str();
  app.add_option("--level", o.level, "BabyAI level the agents play")->capture_default_str();
  app.add_option("--task", o.task, "server task (default: the level's name)");
  app.add_option("--episodes", o.episodes, "episodes in all")->capture_default_str();
  app.add_option("--concurrency", o.concurrency, "episodes run at once (threads)")
      ->capture_default_str();
  app.add_option("--seed", o.seed, "env seed of episode 0 (episode i uses seed + i)")
      ->capture_default_str();
  app.add_option("--history", o.history, "history mode: abstract | full")->capture_default_str();
  app.add_flag("--greedy", o.greedy, "ask for the most probable subgoal instead of a sample");
  app.add_flag("--eval", o.eval, "mark episodes as evaluation (training_enabled false)");
  app.add_option("--budget", o.budget, "primitive steps per subgoal")->capture_default_str();
  app.add_option("--skills", o.skills,
                 "oracle (the env's privileged planner, local), pretrained (trained skill "
                 "networks of --skills-dir, local) or server (RunSkill: the server's trained "
                 "skills)")
      ->capture_default_str();
  app.add_option("--skills-dir", o.skills_dir,
                 "trained skills for --skills pretrained (default skills/pretrained)");
  app.add_option("--record", o.record, "write episode 0 as a GIF (or .mp4)");
  app.add_option("--run-id", o.run_id, "run id (default: random per process)");
  app.add_option("--ack-log", o.ack_log, "append every acknowledged report to this file");
  app.add_option("--retry-s", o.retry_s, "how long to retry UNAVAILABLE and friends")
      ->capture_default_str();
  app.add_option("--timeout-ms", o.timeout_ms, "deadline of each call")->capture_default_str();
  app.add_flag("--tls", o.tls, "connect with TLS");
  app.add_option("--ca", o.ca_file, "PEM roots that verify the server (default: the system's)");
  app.add_option("--cert", o.cert_file, "PEM client certificate, for a server that asks");
  app.add_option("--key", o.key_file, "PEM key of --cert");
  app.add_flag("--quiet", o.quiet, "no per-episode lines");
  app.add_option("--observations", o.observations,
                 "what the robot sends: symbolic (the 7x7x3 views) | png | raw (the views "
                 "rendered as --image-size RGB images, as a camera robot sends its frames)")
      ->capture_default_str()
      ->check(CLI::IsMember({"symbolic", "png", "raw"}));
  app.add_option("--image-size", o.image_size,
                 "side of the images for png and raw (the server's ObservationSpec)")
      ->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  try {
    return run(o);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "vlmhrl-agent: %s\n", e.what());
    return 2;
  }
}
