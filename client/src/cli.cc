// run_cli: the global flags, one registered subcommand per file of cli/, and the dispatch.
#include "vlmhrl/client/cli.h"

#include <CLI/CLI.hpp>
#include <algorithm>
#include <cstdlib>
#include <fstream>
#include <vector>

#include "cli/command.h"
#include "vlmhrl/client/client.h"

namespace vlmhrl::client {

int run_cli(const std::vector<std::string>& args, CliIo io, LevelStartSource levels) {
  CLI::App app{"vlmhrl: talk to a vlmhrl server", "vlmhrl"};
  app.require_subcommand(1);
  app.option_defaults()->always_capture_default();
  ClientOptions opts;
  if (const char* env = std::getenv("VLMHRL_SERVER")) opts.target = env;
  if (const char* env = std::getenv("VLMHRL_TOKEN")) opts.admin_token = env;
  int timeout_ms = 10'000;
  cli::Context ctx{false, io, std::move(levels)};
  std::string server_file;
  if (const char* env = std::getenv("VLMHRL_SERVER_FILE")) server_file = env;
  app.add_option("--server", opts.target, "server address host:port (env VLMHRL_SERVER)")
      ->capture_default_str();
  app.add_option("--server-file", server_file,
                 "read the server address from this file, as vlmhrl-server --address-file "
                 "writes it (env VLMHRL_SERVER_FILE)");
  app.add_option("--token", opts.admin_token, "admin bearer token (env VLMHRL_TOKEN)");
  app.add_flag("--tls", opts.tls, "connect with TLS");
  app.add_option("--ca", opts.ca_file, "PEM roots that verify the server (default: the system's)");
  app.add_option("--cert", opts.cert_file, "PEM client certificate, for a server that asks");
  app.add_option("--key", opts.key_file, "PEM key of --cert");
  app.add_option("--timeout-ms", timeout_ms, "deadline of each call");
  app.add_flag("--json", ctx.json, "print protobuf JSON instead of text");

  const std::vector<cli::Command> commands = {
      cli::add_propose_command(app), cli::add_report_command(app), cli::add_train_command(app),
      cli::add_jobs_command(app),    cli::add_watch_command(app),  cli::add_cancel_command(app),
      cli::add_health_command(app),  cli::add_info_command(app)};

  std::vector<std::string> argv_rev(args.rbegin(), args.rend());
  try {
    app.parse(argv_rev);
  } catch (const CLI::ParseError& e) {
    // A word where a command belongs: name the commands instead of "a subcommand is required".
    const std::vector<std::string> rest = app.remaining();
    const bool no_command = std::none_of(commands.begin(), commands.end(),
                                         [](const cli::Command& c) { return c.app->parsed(); });
    if (no_command && !rest.empty() && rest.front().rfind("-", 0) != 0) {
      std::string names;
      for (const cli::Command& c : commands)
        names += (names.empty() ? "" : ", ") + c.app->get_name();
      io.err << "vlmhrl: unknown command '" << rest.front() << "' (commands: " << names
             << "; vlmhrl --help)\n";
      return 2;
    }
    return app.exit(e, io.out, io.err) == 0 ? 0 : 2;
  }
  opts.timeout = std::chrono::milliseconds(timeout_ms);
  if (!server_file.empty()) {
    std::ifstream in(server_file);
    std::string line;
    if (!in || !std::getline(in, line) || line.empty()) {
      io.err << "error: --server-file " << server_file
             << ": cannot read an address (is the server running with --address-file?)\n";
      return 2;
    }
    opts.target = line;
  }

  try {
    Client client(opts);
    for (const cli::Command& c : commands) {
      if (c.app->parsed()) return c.run(client, ctx);
    }
  } catch (const std::exception& e) {
    io.err << "error: " << e.what() << "\n";
    return 2;
  }
  return 2;
}

}  // namespace vlmhrl::client
