// run_cli: the global flags, one registered subcommand per file of cli/, and the dispatch.
#include "vlmhrl/client/cli.h"

#include <CLI/CLI.hpp>
#include <cstdlib>
#include <vector>

#include "cli/command.h"
#include "vlmhrl/client/client.h"

namespace vlmhrl::client {

int run_cli(const std::vector<std::string>& args, CliIo io) {
  CLI::App app{"vlmhrl: talk to a vlmhrl server"};
  app.require_subcommand(1);
  ClientOptions opts;
  if (const char* env = std::getenv("VLMHRL_SERVER")) opts.target = env;
  if (const char* env = std::getenv("VLMHRL_TOKEN")) opts.admin_token = env;
  int timeout_ms = 10'000;
  cli::Context ctx{false, io};
  app.add_option("--server", opts.target, "server address host:port (env VLMHRL_SERVER)");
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
    return app.exit(e, io.out, io.err) == 0 ? 0 : 2;
  }
  opts.timeout = std::chrono::milliseconds(timeout_ms);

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
