#include "vlmhrl/client/cli.h"

#include <google/protobuf/util/json_util.h>

#include <CLI/CLI.hpp>
#include <cctype>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <random>
#include <sstream>

#include "vlmhrl/client/client.h"

namespace vlmhrl::client {
namespace {

namespace pb = google::protobuf;

std::string to_json(const pb::Message& m) {
  pb::util::JsonPrintOptions opts;
  opts.add_whitespace = true;
  opts.preserve_proto_field_names = true;
  opts.always_print_primitive_fields = true;
  std::string out;
  const auto status = pb::util::MessageToJsonString(m, &out, opts);
  if (!status.ok()) return "{\"error\": \"cannot print message as JSON\"}\n";
  return out;
}

void read_json(const std::string& path, pb::Message* m) {
  std::stringstream ss;
  if (path == "-") {
    ss << std::cin.rdbuf();
  } else {
    std::ifstream in(path);
    if (!in) throw std::invalid_argument("--request: cannot read " + path);
    ss << in.rdbuf();
  }
  const auto status = pb::util::JsonStringToMessage(ss.str(), m);
  if (!status.ok()) {
    throw std::invalid_argument("--request: not a valid " + m->GetTypeName() + ": " +
                                std::string(status.message()));
  }
}

std::string random_run_id() {
  std::random_device rd;
  std::ostringstream s;
  s << "cli-" << std::hex << std::setw(8) << std::setfill('0') << rd() << std::setw(8) << rd();
  return s.str();
}

std::string hex_decode(const std::string& hex) {
  if (hex.size() % 2 != 0) throw std::invalid_argument("--obs-hex: odd number of hex digits");
  std::string out;
  for (std::size_t i = 0; i < hex.size(); i += 2) {
    out.push_back(static_cast<char>(std::stoi(hex.substr(i, 2), nullptr, 16)));
  }
  return out;
}

int fail(CliIo& io, const grpc::Status& st) {
  io.err << "error: " << status_code_name(st.error_code()) << ": " << st.error_message() << "\n";
  return 1;
}

void print_job(std::ostream& out, const v1::TrainJob& j) {
  const auto& r = j.request();
  out << j.id() << "  " << wire::job_state_name(j.state()) << "  "
      << v1::TrainTarget_Name(r.target()).substr(13) << " "
      << (r.skill().empty() ? r.level() : r.skill());
  if (!r.label().empty()) out << "  \"" << r.label() << "\"";
  out << "  " << j.progress().frames() << "/" << r.frames() << " frames";
  if (j.progress().policy_version() != 0) out << "  published v" << j.progress().policy_version();
  if (!j.error().empty()) out << "  error: " << j.error();
  out << "\n";
}

// Follows a job until it ends or the user interrupts; prints the bar or JSON lines.
int follow(Client& client, const std::string& id, bool json, CliIo& io) {
  v1::TrainProgress last;
  std::string last_line;
  bool any = false;
  bool detached = false;
  const grpc::Status st = client.watch(
      id,
      [&](const v1::TrainProgress& p) {
        last = p;
        any = true;
        if (json) {
          pb::util::JsonPrintOptions o;
          o.preserve_proto_field_names = true;
          std::string line;
          (void)pb::util::MessageToJsonString(p, &line, o);
          io.out << line << "\n" << std::flush;
        } else if (io.tty) {
          io.out << "\r" << progress_line(p) << "\x1b[K" << std::flush;
        } else {
          // Without a terminal, one line per distinct snapshot (a checkpoint alone changes
          // nothing printed).
          std::string line = progress_line(p);
          if (line != last_line) io.out << line << "\n" << std::flush;
          last_line = std::move(line);
        }
      },
      io.interrupted, &detached);
  if (io.tty && !json && any) io.out << "\n";
  if (detached) {
    io.err << "detached from " << id << "; the job keeps running (vlmhrl watch " << id << ")\n";
    return 0;
  }
  if (!st.ok()) return fail(io, st);
  if (!any || !wire::is_terminal(last.state())) {
    io.err << "error: the progress stream of " << id << " ended before the job did\n";
    return 1;
  }
  if (!json) io.out << id << " " << wire::job_state_name(last.state()) << "\n";
  if (last.state() != v1::JOB_STATE_SUCCEEDED) {
    v1::TrainJob job;
    if (client.get_job(id, &job).ok() && !job.error().empty()) {
      io.err << id << ": " << job.error() << "\n";
    }
    return 1;
  }
  return 0;
}

template <typename Enum>
Enum parse_enum(const std::string& flag, const std::string& prefix, std::string value,
                bool (*parse)(const std::string&, Enum*)) {
  for (char& c : value) c = c == '-' ? '_' : static_cast<char>(std::toupper(c));
  Enum e{};
  if (!parse(prefix + value, &e) && !parse(value, &e)) {
    throw std::invalid_argument(flag + ": unknown value \"" + value + "\"");
  }
  return e;
}

}  // namespace

std::string progress_line(const v1::TrainProgress& p, int width) {
  const double frac =
      p.target_frames() == 0
          ? 0.0
          : std::min(1.0, static_cast<double>(p.frames()) / static_cast<double>(p.target_frames()));
  const int filled = static_cast<int>(frac * width + 0.5);
  std::ostringstream s;
  s << "[" << std::string(static_cast<std::size_t>(filled), '#')
    << std::string(static_cast<std::size_t>(width - filled), '.') << "] " << std::fixed
    << std::setprecision(1) << std::setw(5) << frac * 100.0 << "%  " << p.frames() << "/"
    << p.target_frames() << " frames  iter " << p.iteration();
  if (p.frames_per_second() > 0)
    s << "  " << std::setprecision(0) << p.frames_per_second() << " fps";
  s << std::setprecision(3) << "  eval " << p.eval_return_mean();
  if (p.policy_version() > 0) s << "  published v" << p.policy_version();
  s << "  " << wire::job_state_name(p.state());
  if (!p.message().empty()) s << "  " << p.message();
  return s.str();
}

int run_cli(const std::vector<std::string>& args, CliIo io) {
  CLI::App app{"vlmhrl: talk to a vlmhrl server"};
  app.require_subcommand(1);
  ClientOptions opts;
  if (const char* env = std::getenv("VLMHRL_SERVER")) opts.target = env;
  if (const char* env = std::getenv("VLMHRL_TOKEN")) opts.admin_token = env;
  int timeout_ms = 10'000;
  bool json = false;
  app.add_option("--server", opts.target, "server address host:port (env VLMHRL_SERVER)");
  app.add_option("--token", opts.admin_token, "admin bearer token (env VLMHRL_TOKEN)");
  app.add_flag("--tls", opts.tls, "connect with TLS");
  app.add_option("--ca", opts.ca_file, "PEM roots that verify the server (default: the system's)");
  app.add_option("--cert", opts.cert_file, "PEM client certificate, for a server that asks");
  app.add_option("--key", opts.key_file, "PEM key of --cert");
  app.add_option("--timeout-ms", timeout_ms, "deadline of each call");
  app.add_flag("--json", json, "print protobuf JSON instead of text");

  // propose
  auto* propose = app.add_subcommand("propose", "ask for the next subgoal of an episode");
  std::string p_request, p_task, p_episode, p_run, p_goal, p_obs;
  std::uint64_t p_seed = 0;
  bool p_greedy = false;
  propose->add_option("--request", p_request, "ProposeSubgoalRequest as JSON file ('-' stdin)");
  propose->add_option("--task", p_task, "task name (overrides the request's)");
  propose->add_option("--episode", p_episode, "episode id");
  propose->add_option("--run", p_run, "run id (default: random)");
  propose->add_option("--goal", p_goal, "mission text (without --request)");
  propose->add_option("--obs-hex", p_obs, "initial symbolic observation, 147 bytes as hex");
  propose->add_option("--seed", p_seed, "sampling seed (0: derived by the server)");
  propose->add_flag("--greedy", p_greedy, "most probable subgoal");

  // report
  auto* report = app.add_subcommand("report", "report a finished subgoal");
  std::string r_request;
  report->add_option("--request", r_request, "ReportSubgoalResultRequest as JSON ('-' stdin)")
      ->required();

  // train
  auto* train = app.add_subcommand("train", "start a training job and follow its progress");
  std::string t_target, t_level, t_skill, t_source, t_lm_mode, t_preset, t_history, t_label, t_init;
  float t_lr = 0;
  std::uint64_t t_frames = 0, t_seed = 0, t_eval_interval = 0;
  std::uint32_t t_episodes = 0, t_minibatch = 0, t_epochs = 0, t_budget = 0, t_eval_episodes = 0;
  bool t_publish = false, t_detach = false;
  train->add_option("--target", t_target, "high-level, skill or baseline")->required();
  train->add_option("--level", t_level, "testing level (high-level, baseline)");
  train->add_option("--skill", t_skill, "skill name (skill)");
  train->add_option("--source", t_source, "simulated or reported");
  train->add_option("--lm-mode", t_lm_mode, "random-init, tune-all or frozen-all");
  train->add_option("--lm-preset", t_preset, "small or distilgpt2");
  train->add_option("--history-mode", t_history, "full or abstract");
  train->add_option("--lr", t_lr, "learning rate");
  train->add_option("--frames", t_frames, "frame budget");
  train->add_option("--seed", t_seed, "seed");
  train->add_option("--episodes-per-iteration", t_episodes, "episodes per PPO iteration");
  train->add_option("--minibatch-episodes", t_minibatch, "episodes per minibatch");
  train->add_option("--epochs", t_epochs, "PPO epochs per iteration");
  train->add_option("--skill-budget-steps", t_budget, "steps per subgoal");
  train->add_option("--eval-interval-frames", t_eval_interval, "frames between evaluations");
  train->add_option("--eval-episodes", t_eval_episodes, "episodes per evaluation");
  train->add_option("--init-checkpoint", t_init, "checkpoint to start from");
  train->add_option("--label", t_label, "label shown in job lists");
  train->add_flag("--publish-during-training", t_publish, "publish each improved policy");
  train->add_flag("--detach", t_detach, "print the job and return at once");

  auto* jobs = app.add_subcommand("jobs", "list training jobs, newest first");
  std::uint32_t j_limit = 0;
  std::vector<std::string> j_states;
  jobs->add_option("--limit", j_limit, "most jobs (default 50)");
  jobs->add_option("--state", j_states, "only these states (queued, running, ...)");

  auto* watch = app.add_subcommand("watch", "follow a job's progress until it ends");
  std::string w_id;
  watch->add_option("job_id", w_id, "job id")->required();

  auto* cancel = app.add_subcommand("cancel", "cancel a job");
  std::string c_id;
  cancel->add_option("job_id", c_id, "job id")->required();

  auto* health = app.add_subcommand("health", "liveness and readiness");
  std::string h_service;
  bool h_service_set = false;
  health->add_option_function<std::string>(
      "--service", [&](const std::string& s) { h_service = s, h_service_set = true; },
      "check one service (\"\" = liveness)");

  auto* info = app.add_subcommand("info", "describe the server");

  std::vector<std::string> argv_rev(args.rbegin(), args.rend());
  try {
    app.parse(argv_rev);
  } catch (const CLI::ParseError& e) {
    return app.exit(e, io.out, io.err) == 0 ? 0 : 2;
  }
  opts.timeout = std::chrono::milliseconds(timeout_ms);

  try {
    Client client(opts);
    if (propose->parsed()) {
      v1::ProposeSubgoalRequest req;
      if (!p_request.empty()) {
        read_json(p_request, &req);
      } else {
        if (p_task.empty() || p_goal.empty() || p_obs.empty()) {
          throw std::invalid_argument("propose: give --request, or --task, --goal and --obs-hex");
        }
        req.mutable_history()->set_goal(p_goal);
        req.mutable_history()->mutable_initial_observation()->mutable_symbolic()->set_grid(
            hex_decode(p_obs));
      }
      if (!p_task.empty()) req.mutable_task()->set_name(p_task);
      if (!p_episode.empty()) req.set_episode_id(p_episode);
      if (!p_run.empty()) req.set_run_id(p_run);
      if (req.run_id().empty()) req.set_run_id(random_run_id());
      if (req.episode_id().empty()) req.set_episode_id("cli-episode");
      if (p_seed != 0) req.set_seed(p_seed);
      if (p_greedy) req.set_greedy(true);
      if (req.subgoal_seq() == 0)
        req.set_subgoal_seq(static_cast<std::uint32_t>(req.history().subgoals_size()));
      v1::ProposeSubgoalResponse resp;
      const grpc::Status st = client.propose(req, &resp);
      if (!st.ok()) return fail(io, st);
      if (json) {
        io.out << to_json(resp);
      } else {
        io.out << "subgoal " << resp.subgoal_id() << ": " << resp.subgoal_text() << "  (skill "
               << resp.skill() << ")\n"
               << std::fixed << std::setprecision(4) << "value " << resp.value() << "  log_prob "
               << resp.log_prob() << "  policy v" << resp.policy_version() << "\nprobs";
        for (float p : resp.probs()) io.out << " " << p;
        io.out << "\n";
      }
      return 0;
    }
    if (report->parsed()) {
      v1::ReportSubgoalResultRequest req;
      read_json(r_request, &req);
      v1::ReportSubgoalResultResponse resp;
      const grpc::Status st = client.report(req, &resp);
      if (!st.ok()) return fail(io, st);
      if (json) {
        io.out << to_json(resp);
      } else {
        io.out << (resp.duplicate() ? "duplicate (already stored)" : "stored") << ": "
               << resp.stored_subgoals() << " subgoals of the episode stored; policy v"
               << resp.policy_version() << "\n";
      }
      return 0;
    }
    if (train->parsed()) {
      v1::TrainRequest req;
      req.set_target(parse_enum<v1::TrainTarget>("--target", "TRAIN_TARGET_", t_target,
                                                 &v1::TrainTarget_Parse));
      req.set_level(t_level);
      req.set_skill(t_skill);
      if (!t_source.empty()) {
        req.set_source(parse_enum<v1::ExperienceSource>("--source", "EXPERIENCE_SOURCE_", t_source,
                                                        &v1::ExperienceSource_Parse));
      }
      if (!t_lm_mode.empty()) {
        req.set_lm_mode(
            parse_enum<v1::LmMode>("--lm-mode", "LM_MODE_", t_lm_mode, &v1::LmMode_Parse));
      }
      if (!t_history.empty()) {
        req.set_history_mode(parse_enum<v1::HistoryMode>("--history-mode", "HISTORY_MODE_",
                                                         t_history, &v1::HistoryMode_Parse));
      }
      req.set_lm_preset(t_preset);
      req.set_lr(t_lr);
      req.set_frames(t_frames);
      req.set_seed(t_seed);
      req.set_episodes_per_iteration(t_episodes);
      req.set_minibatch_episodes(t_minibatch);
      req.set_epochs(t_epochs);
      req.set_skill_budget_steps(t_budget);
      req.set_eval_interval_frames(t_eval_interval);
      req.set_eval_episodes(t_eval_episodes);
      req.set_init_checkpoint(t_init);
      req.set_publish_during_training(t_publish);
      req.set_label(t_label);
      v1::TrainJob job;
      const grpc::Status st = client.train(req, &job);
      if (!st.ok()) return fail(io, st);
      if (t_detach || json) {
        if (json) {
          io.out << to_json(job);
        } else {
          print_job(io.out, job);
        }
        if (t_detach) return 0;
      } else {
        io.err << "started " << job.id() << " (Ctrl-C detaches; the job keeps running)\n";
      }
      return follow(client, job.id(), json, io);
    }
    if (jobs->parsed()) {
      v1::ListTrainJobsRequest req;
      req.set_limit(j_limit);
      for (const std::string& s : j_states) {
        req.add_states(parse_enum<v1::JobState>("--state", "JOB_STATE_", s, &v1::JobState_Parse));
      }
      v1::ListTrainJobsResponse resp;
      const grpc::Status st = client.list_jobs(req, &resp);
      if (!st.ok()) return fail(io, st);
      if (json) {
        io.out << to_json(resp);
      } else if (resp.jobs().empty()) {
        io.out << "no jobs\n";
      } else {
        for (const auto& j : resp.jobs()) print_job(io.out, j);
      }
      return 0;
    }
    if (watch->parsed()) return follow(client, w_id, json, io);
    if (cancel->parsed()) {
      v1::TrainJob job;
      const grpc::Status st = client.cancel(c_id, &job);
      if (!st.ok()) return fail(io, st);
      if (json) {
        io.out << to_json(job);
      } else {
        io.out << "cancel requested: ";
        print_job(io.out, job);
      }
      return 0;
    }
    if (health->parsed()) {
      std::vector<std::pair<std::string, std::string>> checks;
      if (h_service_set) {
        checks.emplace_back(h_service, h_service.empty() ? "liveness" : h_service);
      } else {
        checks = {{"", "liveness"}, {"vlmhrl.v1.SubgoalService", "readiness"}};
      }
      bool all_serving = true;
      for (const auto& [service, label] : checks) {
        Health h = Health::kUnknown;
        const grpc::Status st = client.health(service, &h);
        if (!st.ok() && st.error_code() != grpc::StatusCode::NOT_FOUND) return fail(io, st);
        if (st.error_code() == grpc::StatusCode::NOT_FOUND) h = Health::kServiceUnknown;
        all_serving = all_serving && h == Health::kServing;
        if (json) {
          io.out << "{\"service\": \"" << service << "\", \"status\": \"" << health_name(h)
                 << "\"}\n";
        } else {
          io.out << label << ": " << health_name(h) << "\n";
        }
      }
      return all_serving ? 0 : 1;
    }
    if (info->parsed()) {
      v1::ServerInfo si;
      const grpc::Status st = client.info(&si);
      if (!st.ok()) return fail(io, st);
      if (json) {
        io.out << to_json(si);
        return 0;
      }
      io.out << "vlmhrl " << si.version() << " (" << si.source_revision() << ")  policy v"
             << si.policy_version() << "  model "
             << (si.model().preset().empty()
                     ? std::string("none (baseline policy)")
                     : si.model().preset() + ", " + std::to_string(si.model().parameters()) +
                           " parameters")
             << (si.admin_token_required() ? "  admin token required" : "") << "\n";
      for (const auto& t : si.tasks()) {
        io.out << "task " << t.name() << "  policy v" << t.policy_version() << "\n";
        for (const auto& s : t.subgoals()) {
          io.out << "  " << s.id() << "  " << s.text() << "  (" << s.skill() << ")\n";
        }
      }
      if (si.skills().empty()) io.out << "skills: none loaded\n";
      for (const auto& k : si.skills()) {
        io.out << "skill " << k.name() << "  " << k.level() << "  success " << k.success_rate()
               << "\n";
      }
      const auto& l = si.limits();
      io.out << "limits: receive " << l.max_receive_message_bytes() << " B, send "
             << l.max_send_message_bytes() << " B, queue " << l.max_queue_depth() << ", batch "
             << l.max_batch_size() << " within " << l.max_batch_delay_us() << " us, deadline "
             << l.default_deadline_ms() << " ms, idle " << l.episode_idle_timeout_s() << " s\n";
      return 0;
    }
  } catch (const std::exception& e) {
    io.err << "error: " << e.what() << "\n";
    return 2;
  }
  return 2;
}

}  // namespace vlmhrl::client
