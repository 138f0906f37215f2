#include <google/protobuf/util/json_util.h>

#include <fstream>
#include <iomanip>
#include <iostream>
#include <random>
#include <sstream>

#include "command.h"

namespace vlmhrl::client {

namespace pb = google::protobuf;

namespace cli {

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

int fail(const CliIo& io, const grpc::Status& st) {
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

int follow(Client& client, const std::string& id, bool json, const CliIo& io) {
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

}  // namespace cli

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

}  // namespace vlmhrl::client
