#include <google/protobuf/util/json_util.h>

#include <fstream>
#include <iomanip>
#include <iostream>
#include <optional>
#include <random>
#include <sstream>

#include "command.h"

namespace vlmhrl::client {

namespace pb = google::protobuf;

namespace cli {

std::string to_json(const pb::Message& m) {
  pb::util::JsonPrintOptions opts;
  opts.preserve_proto_field_names = true;
  opts.always_print_primitive_fields = true;
  std::string out;
  const auto status = pb::util::MessageToJsonString(m, &out, opts);
  if (!status.ok()) return "{\"error\": \"cannot print message as JSON\"}\n";
  return out + "\n";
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

std::string enum_choices(const pb::EnumDescriptor* d, const std::string& prefix) {
  std::string out;
  for (int i = 0; i < d->value_count(); ++i) {
    if (d->value(i)->number() == 0) continue;
    std::string name = d->value(i)->name();
    if (name.rfind(prefix, 0) == 0) name = name.substr(prefix.size());
    for (char& c : name) c = c == '_' ? '-' : static_cast<char>(std::tolower(c));
    out += (out.empty() ? "" : ", ") + name;
  }
  return out;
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
  ProgressStyle style;
  v1::TrainJob job;
  if (client.get_job(id, &job).ok() && job.request().source() == v1::EXPERIENCE_SOURCE_REPORTED) {
    style.evaluations = false;
  }
  if (io.tty) style.max_columns = (io.columns > 0 ? io.columns : 80) - 1;
  v1::TrainProgress last;
  bool any = false;
  bool detached = false;
  // Without a terminal, one line per iteration (and per state change), printed when the
  // next one begins, so that it carries what the iteration published.
  std::optional<v1::TrainProgress> pending;
  auto emit_pending = [&] {
    if (pending) io.out << progress_line(*pending, style) << "\n" << std::flush;
    pending.reset();
  };
  const grpc::Status st = client.watch(
      id,
      [&](const v1::TrainProgress& p) {
        last = p;
        any = true;
        if (json) {
          io.out << to_json(p) << std::flush;
        } else if (io.tty) {
          io.out << "\r" << progress_line(p, style) << "\x1b[K" << std::flush;
        } else {
          if (pending && (pending->iteration() != p.iteration() || pending->state() != p.state())) {
            emit_pending();
          }
          pending = p;
        }
      },
      io.interrupted, &detached);
  if (!json && !io.tty) emit_pending();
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
  v1::TrainJob final_job;
  const bool have_job = client.get_job(id, &final_job).ok();
  if (!json) {
    io.out << id << " " << wire::job_state_name(last.state());
    if (have_job && !final_job.publish_decision().empty()) {
      io.out << ": " << final_job.publish_decision();
    }
    io.out << "\n";
  }
  if (last.state() != v1::JOB_STATE_SUCCEEDED) {
    if (have_job && !final_job.error().empty()) io.err << id << ": " << final_job.error() << "\n";
    return 1;
  }
  return 0;
}

}  // namespace cli

std::string progress_line(const v1::TrainProgress& p, const ProgressStyle& style) {
  const int width = style.bar_width;
  const std::uint64_t shown = std::min(p.frames(), p.target_frames());
  const double frac = p.target_frames() == 0
                          ? 0.0
                          : static_cast<double>(shown) / static_cast<double>(p.target_frames());
  const int filled = static_cast<int>(frac * width + 0.5);
  std::ostringstream s;
  s << "[" << std::string(static_cast<std::size_t>(filled), '#')
    << std::string(static_cast<std::size_t>(width - filled), '.') << "] " << std::fixed
    << std::setprecision(1) << std::setw(5) << frac * 100.0 << "%  " << shown << "/"
    << p.target_frames() << " frames";
  if (p.frames() > p.target_frames() && p.target_frames() > 0)
    s << " (+" << p.frames() - p.target_frames() << ")";
  s << "  iter " << p.iteration();
  if (p.frames_per_second() > 0)
    s << "  " << std::setprecision(0) << p.frames_per_second() << " fps";
  if (style.evaluations) {
    s << std::setprecision(3) << "  eval " << p.eval_return_mean() << " (success "
      << std::setprecision(2) << p.eval_success_rate() << ")";
  } else if (p.iteration() > 0) {
    s << std::setprecision(3) << "  reported return " << p.train_return_mean();
  }
  if (p.policy_version() > 0) s << "  published v" << p.policy_version();
  s << "  " << wire::job_state_name(p.state());
  if (!p.message().empty()) s << "  " << p.message();
  std::string line = s.str();
  if (style.max_columns > 3 && static_cast<int>(line.size()) > style.max_columns) {
    line.resize(static_cast<std::size_t>(style.max_columns - 3));
    line += "...";
  }
  return line;
}

}  // namespace vlmhrl::client
