// vlmhrl-example-robot: a complete robot client, written against the wire contract alone
// (proto/vlmhrl/v1/subgoal.proto and gRPC), as a robot team would write theirs. See
// docs/robots.md.
//
// The robot sorts parcels for the task SortParcel (client/examples/parcel-tasks.json): a parcel
// lies face down; "scan the label" turns it so the camera sees its colour (red: left, blue:
// right); "push it left" or "push it right" ends the episode, paid 1 when the side matches. The
// robot keeps the episode's history itself, asks the server for each subgoal, runs it on its
// own controller (here a few lines of simulation that render camera frames), and reports each
// result so the server can train the task's policy from them.
//
//   vlmhrl-example-robot [--server HOST:PORT] [--episodes N] [--run-id ID] [--seed S]
#include <grpcpp/grpcpp.h>

#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <string>
#include <thread>

#include "vlmhrl/v1/subgoal.grpc.pb.h"

namespace v1 = vlmhrl::v1;

namespace {

constexpr const char* kTask = "SortParcel";

// The parcel and what the camera sees of it.
struct Parcel {
  bool red = false;      // red label: belongs left; blue: right
  bool scanned = false;  // label turned towards the camera
};

// One camera frame as raw RGB bytes at the size the task's policy reads: a grey floor, the
// parcel in the middle (brown while face down, its label colour once scanned), and a marker
// that moves with the arm so consecutive frames differ.
v1::Observation camera_frame(const Parcel& p, int side, int arm) {
  std::string rgb(static_cast<std::size_t>(side) * side * 3, '\x60');
  for (int y = side / 3; y < 2 * side / 3; ++y) {
    for (int x = side / 3; x < 2 * side / 3; ++x) {
      char* px = &rgb[(static_cast<std::size_t>(y) * side + x) * 3];
      px[0] = static_cast<char>(!p.scanned ? 0x80 : p.red ? 0xE0 : 0x20);
      px[1] = static_cast<char>(!p.scanned ? 0x50 : 0x20);
      px[2] = static_cast<char>(!p.scanned ? 0x20 : p.red ? 0x20 : 0xE0);
    }
  }
  for (int x = 0; x < side / 7; ++x)
    rgb[(static_cast<std::size_t>(arm % side) * side + x) * 3] = '\xff';
  v1::Observation o;
  v1::EncodedImage* im = o.mutable_image();
  im->set_data(std::move(rgb));
  im->set_encoding(v1::IMAGE_ENCODING_RAW_RGB);
  im->set_width(static_cast<std::uint32_t>(side));
  im->set_height(static_cast<std::uint32_t>(side));
  return o;
}

// Transient failures (a restarting or overloaded server, a missed deadline) are retried with a
// backoff, or after the server's hint when it sent one; anything else is an answer.
template <typename Call>
grpc::Status with_retries(Call call) {
  int backoff_ms = 50;
  for (int attempt = 0;; ++attempt) {
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
    const grpc::Status s = call(ctx);
    const auto code = s.error_code();
    const bool transient = code == grpc::StatusCode::UNAVAILABLE ||
                           code == grpc::StatusCode::DEADLINE_EXCEEDED ||
                           code == grpc::StatusCode::RESOURCE_EXHAUSTED;
    if (s.ok() || !transient || attempt == 8) return s;
    int wait_ms = backoff_ms;
    const auto& trailers = ctx.GetServerTrailingMetadata();
    if (auto hint = trailers.find("grpc-retry-pushback-ms"); hint != trailers.end()) {
      wait_ms = std::atoi(std::string(hint->second.data(), hint->second.size()).c_str());
    }
    std::fprintf(stderr, "retrying after %s (%d ms)\n", s.error_message().c_str(), wait_ms);
    std::this_thread::sleep_for(std::chrono::milliseconds(wait_ms));
    backoff_ms = std::min(backoff_ms * 2, 2000);
  }
}

[[noreturn]] void die(const std::string& what, const grpc::Status& s) {
  std::fprintf(stderr, "vlmhrl-example-robot: %s: %s (code %d)\n", what.c_str(),
               s.error_message().c_str(), static_cast<int>(s.error_code()));
  std::exit(1);
}

}  // namespace

int main(int argc, char** argv) {
  std::string server = "127.0.0.1:50051", run_id = "parcel-robot-1";
  int episodes = 10;
  unsigned seed = 1;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string flag = argv[i], value = argv[i + 1];
    if (flag == "--server")
      server = value;
    else if (flag == "--episodes")
      episodes = std::atoi(value.c_str());
    else if (flag == "--run-id")
      run_id = value;
    else if (flag == "--seed")
      seed = static_cast<unsigned>(std::atoi(value.c_str()));
    else {
      std::fprintf(stderr, "usage: %s [--server H:P] [--episodes N] [--run-id ID] [--seed S]\n",
                   argv[0]);
      return 2;
    }
  }
  auto stub =
      v1::SubgoalService::NewStub(grpc::CreateChannel(server, grpc::InsecureChannelCredentials()));

  // What the server expects of this task: its goals, subgoals and image size.
  v1::ServerInfo info;
  if (auto s = with_retries([&](grpc::ClientContext& c) {
        return stub->GetServerInfo(&c, v1::GetServerInfoRequest(), &info);
      });
      !s.ok()) {
    die("GetServerInfo", s);
  }
  const v1::TaskInfo* task = nullptr;
  for (const v1::TaskInfo& t : info.tasks()) {
    if (t.name() == kTask) task = &t;
  }
  if (!task || !task->observations().images() || task->goals().empty()) {
    std::fprintf(stderr,
                 "the server has no declared camera task %s (start it with "
                 "--task-file client/examples/parcel-tasks.json)\n",
                 kTask);
    return 1;
  }
  const int side = static_cast<int>(task->observations().image_width());
  std::printf("task %s: %d subgoals, %dx%d images, policy v%llu\n", kTask, task->subgoals_size(),
              side, side, static_cast<unsigned long long>(task->policy_version()));

  std::mt19937 rng(seed);
  double paid = 0.0;
  int reports = 0;
  for (int e = 0; e < episodes; ++e) {
    const std::string episode_id = "parcel-" + std::to_string(seed) + "-" + std::to_string(e);
    Parcel parcel;
    parcel.red = rng() % 2 == 0;
    int arm = 0;
    v1::History history;  // the robot keeps the history; the server only caches it
    history.set_goal(task->goals(0));
    *history.mutable_initial_observation() = camera_frame(parcel, side, arm);
    double episode_return = 0.0;
    for (std::uint32_t seq = 0; seq < 4; ++seq) {
      v1::ProposeSubgoalRequest ask;
      ask.set_episode_id(episode_id);
      ask.set_run_id(run_id);
      ask.set_subgoal_seq(seq);
      ask.mutable_task()->set_name(kTask);
      *ask.mutable_history() = history;
      ask.set_training_enabled(true);  // sample, and let training learn from this episode
      v1::ProposeSubgoalResponse next;
      if (auto s = with_retries(
              [&](grpc::ClientContext& c) { return stub->ProposeSubgoal(&c, ask, &next); });
          !s.ok()) {
        die("ProposeSubgoal", s);
      }

      // The robot's own controller runs the subgoal: three frames of arm motion.
      const std::string& text = next.subgoal_text();
      v1::SubgoalRecord* rec = history.add_subgoals();
      rec->set_subgoal_seq(seq);
      rec->set_subgoal_id(next.subgoal_id());
      rec->set_subgoal_text(text);
      rec->set_skill(next.skill());
      rec->set_start_step(static_cast<std::uint32_t>(arm));
      if (text == "scan the label") parcel.scanned = true;
      for (int k = 0; k < 3; ++k) *rec->add_observations() = camera_frame(parcel, side, ++arm);
      rec->set_end_step(static_cast<std::uint32_t>(arm));
      const bool pushed = text != "scan the label";
      const bool right_side = (text == "push it left") == parcel.red;
      rec->set_status(!pushed || right_side ? v1::SUBGOAL_STATUS_SUCCESS
                                            : v1::SUBGOAL_STATUS_FAILURE);
      rec->set_reward(pushed && right_side ? 1.0 : 0.0);
      // What the server needs to learn from it: the version, log-probability and value it
      // answered with.
      rec->set_policy_version(next.policy_version());
      rec->set_log_prob(next.log_prob());
      rec->set_value(next.value());
      episode_return += rec->reward();
      const bool done = pushed || seq == 3;

      v1::ReportSubgoalResultRequest report;
      report.set_episode_id(episode_id);
      report.set_run_id(run_id);
      *report.mutable_record() = *rec;
      if (seq == 0) {  // the first report says what the episode is
        v1::EpisodeStart* start = report.mutable_start();
        start->mutable_task()->set_name(kTask);
        start->set_goal(history.goal());
        *start->mutable_initial_observation() = history.initial_observation();
      }
      report.set_episode_done(done);
      report.set_episode_return(episode_return);
      report.set_training_enabled(true);
      // Reports are keyed by (run_id, episode_id, subgoal_seq): a retried report that did
      // arrive the first time is answered duplicate, not stored twice.
      v1::ReportSubgoalResultResponse ack;
      if (auto s = with_retries(
              [&](grpc::ClientContext& c) { return stub->ReportSubgoalResult(&c, report, &ack); });
          !s.ok()) {
        die("ReportSubgoalResult", s);
      }
      ++reports;
      if (done) break;
    }
    paid += episode_return;
  }
  std::printf("episodes %d, reports %d, sorted right %.0f%%\n", episodes, reports,
              episodes > 0 ? 100.0 * paid / episodes : 0.0);
  return 0;
}
