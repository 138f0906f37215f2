// Shared helpers of the server and client tests: valid observations and requests, a
// controllable training backend, and an in-process server on 127.0.0.1.
#pragma once

#include <grpcpp/generic/generic_stub.h>
#include <grpcpp/grpcpp.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <filesystem>
#include <memory>
#include <mutex>
#include <random>
#include <string>
#include <thread>

#include "vlmhrl/server/config.h"
#include "vlmhrl/server/server.h"
#include "vlmhrl/server/skill_runner.h"
#include "vlmhrl/server/training.h"
#include "vlmhrl/server/uniform_random_policy.h"
#include "vlmhrl/v1/subgoal.grpc.pb.h"

namespace vlmhrl::testing {

// A plausible BabyAI view: empty floor, a wall row at the top, a red ball ahead.
inline std::string valid_grid() {
  std::string g(147, '\0');
  for (int x = 0; x < 7; ++x) {
    for (int y = 0; y < 7; ++y) {
      const int i = (x * 7 + y) * 3;
      g[i] = y == 0 ? 2 : 1;  // wall / empty
      g[i + 1] = y == 0 ? 5 : 0;
      g[i + 2] = 0;
    }
  }
  const int ball = (3 * 7 + 3) * 3;
  g[ball] = 6;
  g[ball + 1] = 0;
  return g;
}

inline v1::Observation symbolic_obs(std::string grid = valid_grid(), unsigned direction = 0) {
  v1::Observation o;
  o.mutable_symbolic()->set_grid(std::move(grid));
  o.set_direction(direction);
  return o;
}

inline v1::SubgoalRecord record(unsigned seq, unsigned subgoal_id, const std::string& text,
                                const std::string& skill, int n_obs = 2) {
  v1::SubgoalRecord r;
  r.set_subgoal_seq(seq);
  r.set_subgoal_id(subgoal_id);
  r.set_subgoal_text(text);
  r.set_skill(skill);
  r.set_start_step(seq * 10);
  r.set_end_step(seq * 10 + static_cast<unsigned>(n_obs));
  for (int i = 0; i < n_obs; ++i) *r.add_observations() = symbolic_obs();
  r.set_status(v1::SUBGOAL_STATUS_SUCCESS);
  r.set_reward(0.0);
  r.set_policy_version(1);
  r.set_log_prob(-1.0986F);
  return r;
}

// DiscoverHiddenBallBlueBoxR2: 0 "open the blue box"/OpenBox, 1 green ball, 2 red ball.
inline const char* kTask = "DiscoverHiddenBallBlueBoxR2";

inline v1::ProposeSubgoalRequest propose_request(const std::string& episode = "ep-1",
                                                 unsigned n_subgoals = 0) {
  v1::ProposeSubgoalRequest r;
  r.set_episode_id(episode);
  r.set_run_id("run-a");
  r.mutable_task()->set_name(kTask);
  r.mutable_history()->set_goal("pick up the red ball");
  *r.mutable_history()->mutable_initial_observation() = symbolic_obs();
  for (unsigned i = 0; i < n_subgoals; ++i) {
    *r.mutable_history()->add_subgoals() = record(i, 0, "open the blue box", "OpenBox");
  }
  r.set_subgoal_seq(n_subgoals);
  return r;
}

inline v1::ReportSubgoalResultRequest report_request(const std::string& episode, unsigned seq,
                                                     bool done = false) {
  v1::ReportSubgoalResultRequest r;
  r.set_episode_id(episode);
  r.set_run_id("run-a");
  *r.mutable_record() =
      record(seq, seq % 3 == 0 ? 0 : 2, seq % 3 == 0 ? "open the blue box" : "pick up the red ball",
             seq % 3 == 0 ? "OpenBox" : "Pickup");
  if (seq == 0) {
    r.mutable_start()->mutable_task()->set_name(kTask);
    r.mutable_start()->set_goal("pick up the red ball");
    *r.mutable_start()->mutable_initial_observation() = symbolic_obs();
  }
  r.set_episode_done(done);
  r.set_episode_return(done ? 0.9 : 0.0);
  r.set_training_enabled(true);
  return r;
}

// A training backend whose behaviour the test sets: `iterations` steps of `step_ms` each,
// reporting progress and a checkpoint, honouring cancel; throws `fail_with` when set;
// returns a uniform policy stamped with the version the job manager asked for.
class TestBackend final : public server::TrainingBackend {
 public:
  int iterations = 5;
  int step_ms = 20;
  std::string fail_with;
  std::atomic<int> runs{0};
  std::atomic<bool> saw_resume{false};
  // Blocks each iteration until released (when hold is true).
  std::atomic<bool> hold{false};

  server::TrainResult run(const server::TrainConfig& config, server::ProgressSink& sink,
                          const std::atomic<bool>& cancel) override {
    ++runs;
    if (!config.resume_checkpoint.empty()) saw_resume = true;
    for (int i = 1; i <= iterations; ++i) {
      for (int w = 0; hold.load() && !cancel.load() && w < 2000; ++w) {
        std::this_thread::sleep_for(std::chrono::milliseconds(5));
      }
      if (cancel.load()) {
        sink.checkpoint(config.checkpoint_dir + "/iter-" + std::to_string(i - 1));
        return {nullptr, "", ""};
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(step_ms));
      if (!fail_with.empty() && i == 2) throw std::runtime_error(fail_with);
      server::TrainProgressUpdate u;
      u.iteration = static_cast<std::uint64_t>(i);
      u.frames =
          config.frames * static_cast<std::uint64_t>(i) / static_cast<std::uint64_t>(iterations);
      u.train_return_mean = 0.1 * i;
      u.message = "iteration " + std::to_string(i);
      sink.report(u);
      sink.checkpoint(config.checkpoint_dir + "/iter-" + std::to_string(i));
    }
    return {std::make_shared<server::UniformRandomPolicy>(config.next_policy_version),
            config.checkpoint_dir + "/final", ""};
  }
  // load_policy succeeds when `loadable`, recording what it was asked for.
  bool loadable = false;
  std::string loaded_checkpoint;
  server::PolicyPtr load_policy(const std::string& checkpoint, std::uint64_t version) override {
    if (!loadable) return nullptr;
    loaded_checkpoint = checkpoint;
    return std::make_shared<server::UniformRandomPolicy>(version);
  }
  std::string describe() const override { return "test backend"; }
};

// A skill that walks forward, then turns; counts its own steps to show memory per stream.
class CountingSkill final : public server::SkillSession {
 public:
  server::SkillStep step(const std::string&, const server::Observation&) override {
    server::SkillStep s;
    s.action = n_++ < 2 ? 2 : 1;
    s.action_probs.fill(1.0F / server::kNumActions);
    s.value = static_cast<float>(n_);
    return s;
  }
  void reset() override { n_ = 0; }

 private:
  int n_ = 0;
};

class TestSkills final : public server::SkillRunner {
 public:
  std::vector<server::SkillDescription> skills() const override {
    return {{"GoTo", "GoToLocal", 0.97, ""}};
  }
  std::string skill_for(const std::string& text) const override {
    return text.rfind("go to", 0) == 0 ? "GoTo" : "";
  }
  std::unique_ptr<server::SkillSession> open(const std::string& skill) const override {
    if (skill != "GoTo") throw std::invalid_argument("unknown skill " + skill);
    return std::make_unique<CountingSkill>();
  }
};

// The status and reply bytes of a unary call that sends `request` as raw bytes.
struct RawReply {
  grpc::Status status;
  std::string bytes;
};
inline RawReply raw_unary(const std::shared_ptr<grpc::Channel>& channel, const std::string& method,
                          const std::string& request) {
  grpc::GenericStub stub(channel);
  grpc::Slice slice(request);
  grpc::ByteBuffer request_bytes(&slice, 1), response;
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
  std::mutex mu;
  std::condition_variable cv;
  bool done = false;
  RawReply reply;
  stub.UnaryCall(&ctx, method, grpc::StubOptions(), &request_bytes, &response, [&](grpc::Status s) {
    std::lock_guard lock(mu);
    reply.status = s;
    done = true;
    cv.notify_all();
  });
  std::unique_lock lock(mu);
  cv.wait(lock, [&] { return done; });
  std::vector<grpc::Slice> slices;
  (void)response.Dump(&slices);
  for (auto& s : slices) reply.bytes.append(reinterpret_cast<const char*>(s.begin()), s.size());
  return reply;
}

inline std::filesystem::path temp_dir(const std::string& name) {
  std::random_device rd;
  auto dir = std::filesystem::temp_directory_path() /
             ("vlmhrl-" + name + "-" + std::to_string(rd()) + std::to_string(rd()));
  std::filesystem::create_directories(dir);
  return dir;
}

// The three testing levels' subgoal sets, as the vlmhrl-server binary loads them from env/
// (tests/server/app/flamingo_policy_test.cc checks this copy against server_app::level_tasks).
inline std::vector<server::TaskSpec> level_tasks_fixture() {
  return {
      {"DiscoverHiddenBallBlueBoxR2",
       {{"open the blue box", "OpenBox"},
        {"pick up the green ball", "Pickup"},
        {"pick up the red ball", "Pickup"}}},
      {"GoToBallNeighborOpenRoomR2",
       {{"pass the red door", "PassDoor"},
        {"pass the green door", "PassDoor"},
        {"go to the red ball", "GoTo"},
        {"go to the green ball", "GoTo"},
        {"go to the blue ball", "GoTo"},
        {"go to the purple ball", "GoTo"}}},
      {"MoveToNeighborClosedRoomR2",
       {{"open the yellow door", "OpenDoor"},
        {"pass the yellow door", "PassDoor"},
        {"pick up the green ball", "Pickup"},
        {"pick up the red ball", "Pickup"},
        {"drop next to the blue box", "DropNextTo"}}},
  };
}

inline server::ServerConfig test_config(const std::filesystem::path& dir) {
  server::ServerConfig c = server::default_config();
  c.tasks = level_tasks_fixture();
  c.listen = "127.0.0.1:0";
  c.metrics_listen = "";
  c.db_path = (dir / "test.db").string();
  c.checkpoint_dir = (dir / "checkpoints").string();
  c.shutdown_grace_ms = 2000;
  c.log_level = "warn";
  return c;
}

// A running in-process server with stubs on a loopback channel.
struct Running {
  std::unique_ptr<server::Server> server;
  std::shared_ptr<grpc::Channel> channel;
  std::unique_ptr<v1::SubgoalService::Stub> subgoal;
  std::unique_ptr<v1::TrainingService::Stub> training;

  Running(server::ServerConfig config, server::ServerComponents components = {}) {
    server = std::make_unique<server::Server>(std::move(config), std::move(components));
    server->start();
    channel = grpc::CreateChannel("127.0.0.1:" + std::to_string(server->port()),
                                  grpc::InsecureChannelCredentials());
    subgoal = v1::SubgoalService::NewStub(channel);
    training = v1::TrainingService::NewStub(channel);
  }
  std::string address() const { return "127.0.0.1:" + std::to_string(server->port()); }
};

inline void set_deadline(grpc::ClientContext& ctx, int ms = 5000) {
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::milliseconds(ms));
}

// The job's current record (a default record when the call fails).
inline v1::TrainJob get_job(Running& r, const std::string& id) {
  grpc::ClientContext ctx;
  set_deadline(ctx);
  v1::GetTrainJobRequest req;
  req.set_job_id(id);
  v1::TrainJob job;
  if (!r.training->GetTrainJob(&ctx, req, &job).ok()) return {};
  return job;
}

// Polls until the job has ended (SUCCEEDED, FAILED or CANCELLED) or `ms` have passed; the
// caller checks the state it returns.
inline v1::TrainJob wait_job_end(Running& r, const std::string& id, int ms = 240000) {
  v1::TrainJob job;
  for (int waited = 0; waited < ms; waited += 20) {
    job = get_job(r, id);
    if (job.state() >= v1::JOB_STATE_SUCCEEDED) return job;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return job;
}

}  // namespace vlmhrl::testing
