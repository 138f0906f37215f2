// vlmhrl jobs: list training jobs, newest first.
#include <memory>
#include <vector>

#include "command.h"

namespace vlmhrl::client::cli {

Command add_jobs_command(CLI::App& app) {
  struct Options {
    std::uint32_t limit = 0;
    std::vector<std::string> states;
  };
  auto o = std::make_shared<Options>();
  Command c;
  c.app = app.add_subcommand("jobs", "list training jobs, newest first");
  c.app->add_option("--limit", o->limit, "most jobs (default 50)");
  c.app->add_option("--state", o->states, "only these states (queued, running, ...)");
  c.run = [o](Client& client, const Context& ctx) {
    v1::ListTrainJobsRequest req;
    req.set_limit(o->limit);
    for (const std::string& s : o->states) {
      req.add_states(parse_enum<v1::JobState>("--state", "JOB_STATE_", s, &v1::JobState_Parse,
                                              v1::JobState_descriptor()));
    }
    v1::ListTrainJobsResponse resp;
    const grpc::Status st = client.list_jobs(req, &resp);
    if (!st.ok()) return fail(ctx.io, st);
    if (ctx.json) {
      ctx.io.out << to_json(resp);
    } else if (resp.jobs().empty()) {
      ctx.io.out << "no jobs\n";
    } else {
      for (const auto& j : resp.jobs()) print_job(ctx.io.out, j);
    }
    return 0;
  };
  return c;
}

}  // namespace vlmhrl::client::cli
