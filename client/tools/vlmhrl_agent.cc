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
// Prints one line per episode on stderr and a summary on stdout:
//   episodes N success_rate S mean_return R mean_subgoals M errors E ...
#include <grpcpp/grpcpp.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <memory>
#include <mutex>
#include <random>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "vlmhrl/agent/pretrained_skills.h"
#include "vlmhrl/agent/skill_executor.h"
#include "vlmhrl/client/client.h"
#include "vlmhrl/env/levels.h"
#include "vlmhrl/env/render.h"

namespace {

using namespace vlmhrl;
using Clock = std::chrono::steady_clock;

struct Options {
  std::string server = "127.0.0.1:50051";
  std::string level = "DiscoverHiddenBallBlueBoxR2";
  std::string task;  // default: the level
  int episodes = 10;
  int concurrency = 1;
  std::uint64_t seed = 1;
  std::string history = "abstract";
  bool greedy = false;
  bool eval = false;  // training_enabled = false
  int budget = 16;
  std::string skills = "oracle";
  std::string skills_dir;
  std::string record;
  std::string run_id;
  std::string ack_log;
  double retry_s = 60.0;
  bool tls = false;
  std::string ca_file, cert_file, key_file;
  int timeout_ms = 10000;
  bool quiet = false;
  int bench = 0;  // > 0: latency benchmark, this many rounds per thread
  int bench_subgoals = 8;
};

bool retryable(const grpc::Status& s) {
  return s.error_code() == grpc::StatusCode::UNAVAILABLE ||
         s.error_code() == grpc::StatusCode::DEADLINE_EXCEEDED ||
         s.error_code() == grpc::StatusCode::RESOURCE_EXHAUSTED;
}

// Calls `call(&retry_after_ms)` until it succeeds, fails for good, or retry_s have passed.
// Between tries it waits the server's retry hint when it sent one (RESOURCE_EXHAUSTED), else
// a backoff from 50 ms doubling to 1 s.
template <typename F>
grpc::Status with_retries(const Options& o, std::atomic<std::uint64_t>& retries, F call) {
  const auto t0 = Clock::now();
  int delay_ms = 50;
  for (;;) {
    int hint_ms = -1;
    grpc::Status s = call(&hint_ms);
    if (s.ok() || !retryable(s)) return s;
    if (std::chrono::duration<double>(Clock::now() - t0).count() > o.retry_s) return s;
    ++retries;
    std::this_thread::sleep_for(std::chrono::milliseconds(hint_ms > 0 ? hint_ms : delay_ms));
    delay_ms = std::min(delay_ms * 2, 1000);
  }
}

std::string random_run_id() {
  std::random_device rd;
  char buf[32];
  std::snprintf(buf, sizeof buf, "run-%08x%08x", rd(), rd());
  return buf;
}

v1::Observation to_proto(const uint8_t* bytes, int direction) {
  v1::Observation o;
  o.mutable_symbolic()->set_grid(reinterpret_cast<const char*>(bytes), agent::kObservationBytes);
  o.set_direction(static_cast<std::uint32_t>(direction));
  return o;
}

v1::SubgoalStatus to_proto(agent::SubgoalOutcome o) {
  switch (o) {
    case agent::SubgoalOutcome::kSuccess:
      return v1::SUBGOAL_STATUS_SUCCESS;
    case agent::SubgoalOutcome::kFailure:
      return v1::SUBGOAL_STATUS_FAILURE;
    case agent::SubgoalOutcome::kInProgress:
      break;
  }
  return v1::SUBGOAL_STATUS_IN_PROGRESS;
}

// Renders a full-grid frame before every primitive action (and the caller adds the last).
class RecordingExecutor final : public agent::SkillExecutor {
 public:
  RecordingExecutor(agent::SkillExecutor& inner, env::EpisodeVideo& video, std::string mission)
      : inner_(inner), video_(video), mission_(std::move(mission)) {}
  std::string_view name() const override { return inner_.name(); }
  void begin_subgoal(const env::Subgoal& sg, const std::string& text, bool reset) override {
    subgoal_ = text;
    inner_.begin_subgoal(sg, text, reset);
  }
  env::Action act(const env::Env& env, std::span<const uint8_t> obs,
                  const env::SubgoalOracle& oracle) override {
    frame(env);
    return inner_.act(env, obs, oracle);
  }
  void frame(const env::Env& env) {
    video_.add(env::add_caption(env::render_full(env, 24),
                                {mission_, "subgoal: " + subgoal_ + " (oracle skill)"}));
  }

 private:
  agent::SkillExecutor& inner_;
  env::EpisodeVideo& video_;
  std::string mission_, subgoal_;
};

// Runs each primitive step through the server's RunSkill stream (one stream per episode):
// the server's trained skill picks the action; Psi and the step budget stay local
// (agent::run_subgoal), as with oracle skills.
class ServerSkillExecutor final : public agent::SkillExecutor {
 public:
  ServerSkillExecutor(v1::SubgoalService::Stub& stub, std::string episode_id)
      : episode_id_(std::move(episode_id)) {
    ctx_.set_deadline(std::chrono::system_clock::now() + std::chrono::minutes(30));
    stream_ = stub.RunSkill(&ctx_);
  }
  ~ServerSkillExecutor() override {
    if (!finished_) {
      stream_->WritesDone();
      (void)stream_->Finish();
    }
  }
  std::string_view name() const override { return "server"; }
  void begin_subgoal(const env::Subgoal&, const std::string& mission, bool reset) override {
    text_ = mission;
    reset_ = reset;
  }
  env::Action act(const env::Env& env, std::span<const uint8_t> obs,
                  const env::SubgoalOracle&) override {
    v1::RunSkillRequest req;
    req.set_episode_id(episode_id_);
    req.set_subgoal_text(text_);
    *req.mutable_observation() = to_proto(obs.data(), env.agent_dir());
    req.set_reset_memory(reset_);
    reset_ = false;
    v1::RunSkillResponse resp;
    if (!stream_->Write(req) || !stream_->Read(&resp)) {
      stream_->WritesDone();
      const grpc::Status st = stream_->Finish();
      finished_ = true;
      throw std::runtime_error("RunSkill: " +
                               (st.ok() ? std::string("stream ended") : st.error_message()));
    }
    return static_cast<env::Action>(resp.action());
  }

 private:
  std::string episode_id_;
  grpc::ClientContext ctx_;
  std::unique_ptr<grpc::ClientReaderWriter<v1::RunSkillRequest, v1::RunSkillResponse>> stream_;
  std::string text_;
  bool reset_ = true;
  bool finished_ = false;
};

struct EpisodeResult {
  bool finished = false;  // reached the env's end
  bool error = false;
  bool truncated = false;  // cut off at the model's capacity
  double ret = 0.0;
  int subgoals = 0;
  int frames = 0;
  std::string error_message;
};

struct Shared {
  const Options& o;
  client::Client& client;
  v1::SubgoalService::Stub* stub;
  const env::Level& level;
  std::string run_id;
  v1::Task task;
  v1::HistoryMode mode;
  std::mutex mu;
  std::ofstream ack;
  std::vector<double> latencies_ms;
  std::atomic<std::uint64_t> retries{0};
  std::atomic<std::uint64_t> reports{0}, duplicates{0}, cache_hits{0}, proposals{0};
  std::atomic<std::uint64_t> max_version{0};
#ifdef VLMHRL_HAVE_SKILLS
  std::shared_ptr<const skills::SkillLibrary> library{};  // --skills pretrained
#endif
};

EpisodeResult run_episode(Shared& s, int index, env::EpisodeVideo* video) {
  const Options& o = s.o;
  EpisodeResult res;
  env::Env e;
  s.level.reset(e, o.seed + static_cast<std::uint64_t>(index));
  const std::string episode_id = "ep-" + std::to_string(o.seed) + "-" + std::to_string(index);
  std::unique_ptr<agent::SkillExecutor> oracle;
  if (o.skills == "server") {
    oracle = std::make_unique<ServerSkillExecutor>(*s.stub, episode_id);
#ifdef VLMHRL_HAVE_SKILLS
  } else if (s.library) {
    oracle = std::make_unique<agent::PretrainedSkillExecutor>(s.library);
#endif
  } else {
    oracle = agent::make_skill_executor(o.skills);
  }
  std::unique_ptr<RecordingExecutor> recorder;
  if (video) recorder = std::make_unique<RecordingExecutor>(*oracle, *video, e.mission());
  agent::SkillExecutor& executor = recorder ? static_cast<agent::SkillExecutor&>(*recorder)
                                            : static_cast<agent::SkillExecutor&>(*oracle);

  v1::History history;
  history.set_goal(e.mission());
  uint8_t obs0[agent::kObservationBytes];
  e.observe(obs0);
  *history.mutable_initial_observation() = to_proto(obs0, e.agent_dir());
  v1::EpisodeStart start;
  *start.mutable_task() = s.task;
  start.set_goal(history.goal());
  *start.mutable_initial_observation() = history.initial_observation();
  start.set_history_mode(s.mode);

  int previous = -1;
  const auto& set = s.level.subgoals();
  for (std::uint32_t seq = 0;; ++seq) {
    v1::ProposeSubgoalRequest req;
    req.set_episode_id(episode_id);
    req.set_run_id(s.run_id);
    req.set_subgoal_seq(seq);
    *req.mutable_task() = s.task;
    *req.mutable_history() = history;
    req.set_history_mode(s.mode);
    req.set_greedy(o.greedy);
    req.set_training_enabled(!o.eval);
    v1::ProposeSubgoalResponse resp;
    grpc::Status st = with_retries(o, s.retries, [&](int* hint_ms) {
      const auto t0 = Clock::now();
      grpc::Status r = s.client.propose(req, &resp, hint_ms);
      if (r.ok()) {
        const double ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
        std::lock_guard lock(s.mu);
        s.latencies_ms.push_back(ms);
      }
      return r;
    });
    if (st.error_code() == grpc::StatusCode::OUT_OF_RANGE && seq > 0) {
      // The history outgrew the model's token or image capacity: the episode is cut off
      // there (return 0), as the trainer does.
      res.truncated = true;
      res.finished = true;
      res.ret = 0.0;
      return res;
    }
    if (!st.ok()) {
      res.error = true;
      res.error_message =
          "ProposeSubgoal " + client::status_code_name(st.error_code()) + ": " + st.error_message();
      return res;
    }
    ++s.proposals;
    if (resp.cache_hit()) ++s.cache_hits;
    std::uint64_t v = s.max_version.load();
    while (resp.policy_version() > v &&
           !s.max_version.compare_exchange_weak(v, resp.policy_version())) {
    }
    if (resp.subgoal_id() >= set.size()) {
      res.error = true;
      res.error_message = "the server proposed subgoal id " + std::to_string(resp.subgoal_id()) +
                          " outside the level's set";
      return res;
    }
    const env::Subgoal& sg = set[resp.subgoal_id()];
    const int start_step = e.step_count();
    const agent::SubgoalRun run = agent::run_subgoal(e, sg, previous, executor, o.budget);
    previous = sg.id;
    res.frames += run.steps;
    res.ret += run.last_reward;
    ++res.subgoals;

    v1::SubgoalRecord* rec = history.add_subgoals();
    rec->set_subgoal_seq(seq);
    rec->set_subgoal_id(resp.subgoal_id());
    rec->set_subgoal_text(run.text);
    rec->set_skill(resp.skill());
    rec->set_start_step(static_cast<std::uint32_t>(start_step));
    rec->set_end_step(static_cast<std::uint32_t>(e.step_count()));
    for (int k = 0; k < run.steps; ++k) {
      *rec->add_observations() = to_proto(
          &run.observations[static_cast<size_t>(k) * agent::kObservationBytes], e.agent_dir());
    }
    rec->set_status(to_proto(run.outcome));
    rec->set_reward(run.last_reward);
    rec->set_policy_version(resp.policy_version());
    rec->set_log_prob(resp.log_prob());
    rec->set_value(resp.value());

    v1::ReportSubgoalResultRequest rep;
    rep.set_episode_id(episode_id);
    rep.set_run_id(s.run_id);
    *rep.mutable_record() = *rec;
    if (seq == 0) *rep.mutable_start() = start;
    rep.set_episode_done(run.episode_done);
    rep.set_episode_return(res.ret);
    rep.set_training_enabled(!o.eval);
    v1::ReportSubgoalResultResponse ack;
    st = with_retries(o, s.retries,
                      [&](int* hint_ms) { return s.client.report(rep, &ack, hint_ms); });
    if (!st.ok()) {
      res.error = true;
      res.error_message = "ReportSubgoalResult " + client::status_code_name(st.error_code()) +
                          ": " + st.error_message();
      return res;
    }
    ++s.reports;
    if (ack.duplicate()) ++s.duplicates;
    if (s.ack.is_open()) {
      std::lock_guard lock(s.mu);
      s.ack << s.run_id << ' ' << episode_id << ' ' << seq << '\n' << std::flush;
    }
    if (run.episode_done) {
      if (recorder) recorder->frame(e);
      res.finished = true;
      return res;
    }
  }
}

double percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const size_t i = std::min(v.size() - 1, static_cast<size_t>(p * static_cast<double>(v.size())));
  return v[i];
}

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
    *h.mutable_initial_observation() = to_proto(obs0, e.agent_dir());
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
      v1::SubgoalRecord* r = h.add_subgoals();
      r->set_subgoal_seq(static_cast<std::uint32_t>(k));
      r->set_subgoal_id(static_cast<std::uint32_t>(sg.id));
      r->set_subgoal_text(run.text);
      r->set_skill(std::string(env::skill_name(sg.skill)));
      r->set_start_step(static_cast<std::uint32_t>(start_step));
      r->set_end_step(static_cast<std::uint32_t>(e.step_count()));
      for (int i = 0; i < run.steps; ++i) {
        *r->add_observations() = to_proto(
            &run.observations[static_cast<size_t>(i) * agent::kObservationBytes], e.agent_dir());
      }
      r->set_status(to_proto(run.outcome));
      r->set_reward(run.last_reward);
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
int run_bench(const Options& o, Shared& s) {
  const int n = o.bench_subgoals;
  // One history per (caller, round), from different episodes: no request can reuse a state
  // cached for another.
  std::vector<std::vector<v1::History>> histories(static_cast<size_t>(o.concurrency));
  std::uint64_t next_seed = o.seed;
  for (int k = 0; k < o.concurrency; ++k) {
    for (int round = 0; round <= o.bench; ++round) {
      histories[k].push_back(bench_history(s.level, next_seed, n));
      ++next_seed;
    }
  }
  std::vector<double> cold, warm, all;
  std::mutex mu;
  std::atomic<int> failures{0};
  auto request = [&](const v1::History& full, int seq, const std::string& episode) {
    v1::ProposeSubgoalRequest req;
    req.set_episode_id(episode);
    req.set_run_id(s.run_id);
    req.set_subgoal_seq(static_cast<std::uint32_t>(seq));
    *req.mutable_task() = s.task;
    *req.mutable_history()->mutable_initial_observation() = full.initial_observation();
    req.mutable_history()->set_goal(full.goal());
    for (int i = 0; i < seq; ++i) *req.mutable_history()->add_subgoals() = full.subgoals(i);
    req.set_history_mode(s.mode);
    req.set_greedy(o.greedy);
    req.set_training_enabled(false);
    return req;
  };
  auto call = [&](const v1::ProposeSubgoalRequest& req) {
    v1::ProposeSubgoalResponse resp;
    const auto t0 = Clock::now();
    const grpc::Status st = s.client.propose(req, &resp);
    const double ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
    if (!st.ok()) {
      if (failures++ == 0) std::fprintf(stderr, "bench: %s\n", st.error_message().c_str());
      return -1.0;
    }
    return ms;
  };
  // Warm-up: one cold request per thread's history.
  for (int k = 0; k < o.concurrency; ++k)
    call(request(histories[k][o.bench], n, "warmup-" + std::to_string(k)));
  const auto t0 = Clock::now();
  std::atomic<std::uint64_t> calls{0};
  std::vector<std::thread> threads;
  for (int k = 0; k < o.concurrency; ++k) {
    threads.emplace_back([&, k] {
      std::vector<double> c, w, a;
      for (int round = 0; round < o.bench; ++round) {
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
  const auto level = env::make_level(o.level);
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

  Shared s{o,  cl, stub.get(), *level, o.run_id.empty() ? random_run_id() : o.run_id,
           {}, {}, {},         {},     {}};
  s.task.set_name(o.task.empty() ? o.level : o.task);
  s.mode = o.history == "full" ? v1::HISTORY_MODE_FULL : v1::HISTORY_MODE_ABSTRACT;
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
  grpc::Status st = with_retries(o, s.retries, [&](int*) { return cl.info(&info); });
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
    for (const env::Subgoal& sg : set) {
      const std::string_view need = env::skill_name(sg.skill);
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

  if (o.bench > 0) return run_bench(o, s);

  std::unique_ptr<env::EpisodeVideo> video;
  if (!o.record.empty()) video = std::make_unique<env::EpisodeVideo>(o.record, 4.0);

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
  double ret = 0.0, subgoals = 0.0;
  for (const EpisodeResult& r : results) {
    if (r.error) {
      ++errors;
      continue;
    }
    ++done;
    truncated += r.truncated ? 1 : 0;
    ret += r.ret;
    subgoals += r.subgoals;
    successes += r.ret > 0.0 ? 1 : 0;
  }
  const double n = std::max(1, done);
  std::printf(
      "episodes %d success_rate %.3f mean_return %.4f mean_subgoals %.2f truncated %d errors %d | "
      "proposals %llu (%.1f/s) propose_ms p50 %.2f p99 %.2f cache_hits %llu | reports %llu "
      "duplicates %llu retries %llu | policy_version %llu | wall %.1f s\n",
      done, successes / n, ret / n, subgoals / n, truncated, errors,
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
  app.add_option("--bench", o.bench,
                 "latency benchmark instead of episodes: rounds per thread (each: one cold "
                 "request, then seq 0..N of one episode)");
  app.add_option("--bench-subgoals", o.bench_subgoals, "history length N of the benchmark")
      ->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  try {
    return run(o);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "vlmhrl-agent: %s\n", e.what());
    return 2;
  }
}
