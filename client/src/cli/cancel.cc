// vlmhrl cancel JOB: ask a job to stop.
#include <memory>

#include "command.h"

namespace vlmhrl::client::cli {

Command add_cancel_command(CLI::App& app) {
  auto id = std::make_shared<std::string>();
  Command c;
  c.app = app.add_subcommand("cancel", "cancel a job");
  c.app->add_option("job_id", *id, "job id")->required();
  c.run = [id](Client& client, const Context& ctx) {
    v1::TrainJob job;
    const grpc::Status st = client.cancel(*id, &job);
    if (!st.ok()) return fail(ctx.io, st);
    if (ctx.json) {
      ctx.io.out << to_json(job);
    } else {
      ctx.io.out << "cancel requested: ";
      print_job(ctx.io.out, job);
    }
    return 0;
  };
  return c;
}

}  // namespace vlmhrl::client::cli
