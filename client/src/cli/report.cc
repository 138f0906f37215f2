// vlmhrl report: report a finished subgoal.
#include <memory>

#include "command.h"

namespace vlmhrl::client::cli {

Command add_report_command(CLI::App& app) {
  auto request = std::make_shared<std::string>();
  Command c;
  c.app = app.add_subcommand("report", "report a finished subgoal");
  c.app->add_option("--request", *request, "ReportSubgoalResultRequest as JSON ('-' stdin)")
      ->required();
  c.run = [request](Client& client, const Context& ctx) {
    v1::ReportSubgoalResultRequest req;
    read_json(*request, &req);
    v1::ReportSubgoalResultResponse resp;
    const grpc::Status st = client.report(req, &resp);
    if (!st.ok()) return fail(ctx.io, st);
    if (ctx.json) {
      ctx.io.out << to_json(resp);
    } else {
      ctx.io.out << (resp.duplicate() ? "duplicate (already stored)" : "stored") << ": "
                 << resp.stored_subgoals() << " subgoals of the episode stored; policy v"
                 << resp.policy_version() << "\n";
    }
    return 0;
  };
  return c;
}

}  // namespace vlmhrl::client::cli
