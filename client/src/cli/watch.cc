// vlmhrl watch JOB: follow a job's progress until it ends.
#include <memory>

#include "command.h"

namespace vlmhrl::client::cli {

Command add_watch_command(CLI::App& app) {
  auto id = std::make_shared<std::string>();
  Command c;
  c.app = app.add_subcommand("watch", "follow a job's progress until it ends");
  c.app->add_option("job_id", *id, "job id")->required();
  c.run = [id](Client& client, const Context& ctx) {
    return follow(client, *id, ctx.json, ctx.io);
  };
  return c;
}

}  // namespace vlmhrl::client::cli
