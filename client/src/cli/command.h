// What the `vlmhrl` subcommands share: the global flags, the call-and-print helpers, and one
// registration function per subcommand (each in its own file here).
#pragma once

#include <google/protobuf/descriptor.h>
#include <google/protobuf/message.h>

#include <CLI/CLI.hpp>
#include <cctype>
#include <functional>
#include <ostream>
#include <stdexcept>
#include <string>

#include "vlmhrl/client/cli.h"
#include "vlmhrl/client/client.h"

namespace vlmhrl::client::cli {

// The global flags and the streams, as each subcommand sees them.
struct Context {
  bool json = false;
  CliIo io;
  LevelStartSource levels;
};

// A registered subcommand: its parser and what runs when it was given. run returns the exit
// status (0 ok, 1 the server said no, 2 usage).
struct Command {
  CLI::App* app = nullptr;
  std::function<int(Client& client, const Context& context)> run;
};

Command add_propose_command(CLI::App& app);
Command add_report_command(CLI::App& app);
Command add_train_command(CLI::App& app);
Command add_jobs_command(CLI::App& app);
Command add_watch_command(CLI::App& app);
Command add_cancel_command(CLI::App& app);
Command add_health_command(CLI::App& app);
Command add_info_command(CLI::App& app);

// Protobuf JSON with the declared field names, every field printed.
std::string to_json(const google::protobuf::Message& m);
// Reads `m` from a JSON file ('-': stdin); throws std::invalid_argument naming --request.
void read_json(const std::string& path, google::protobuf::Message* m);
std::string random_run_id();
// 147 bytes from hex digits (--obs-hex).
std::string hex_decode(const std::string& hex);
// Prints "error: CODE: message" and gives 1.
int fail(const CliIo& io, const grpc::Status& st);
// One line per job: id, state, target, level or skill, label, frames, version, error.
void print_job(std::ostream& out, const v1::TrainJob& j);
// Follows a job until it ends or the user interrupts; prints the bar or JSON lines.
int follow(Client& client, const std::string& id, bool json, const CliIo& io);

// The values a user may give for an enum flag: its names without `prefix`, lower case with
// dashes ("high-level"), UNSPECIFIED left out.
std::string enum_choices(const google::protobuf::EnumDescriptor* d, const std::string& prefix);

// An enum flag given as "high-level", "HIGH_LEVEL" or "TRAIN_TARGET_HIGH_LEVEL"; an unknown
// value is refused with the valid ones.
template <typename Enum>
Enum parse_enum(const std::string& flag, const std::string& prefix, std::string value,
                bool (*parse)(const std::string&, Enum*),
                const google::protobuf::EnumDescriptor* descriptor) {
  const std::string given = value;
  for (char& c : value) c = c == '-' ? '_' : static_cast<char>(std::toupper(c));
  Enum e{};
  if ((!parse(prefix + value, &e) && !parse(value, &e)) || static_cast<int>(e) == 0) {
    throw std::invalid_argument(flag + ": unknown value \"" + given +
                                "\" (valid: " + enum_choices(descriptor, prefix) + ")");
  }
  return e;
}

}  // namespace vlmhrl::client::cli
