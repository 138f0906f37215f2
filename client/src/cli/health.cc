// vlmhrl health: liveness and readiness (grpc.health.v1).
#include <memory>
#include <utility>
#include <vector>

#include "command.h"

namespace vlmhrl::client::cli {

Command add_health_command(CLI::App& app) {
  struct Options {
    std::string service;
    bool service_set = false;
  };
  auto o = std::make_shared<Options>();
  Command c;
  c.app = app.add_subcommand("health", "liveness and readiness");
  c.app->add_option_function<std::string>(
      "--service", [o](const std::string& s) { o->service = s, o->service_set = true; },
      "check one service (\"\" = liveness)");
  c.run = [o](Client& client, const Context& ctx) {
    std::vector<std::pair<std::string, std::string>> checks;
    if (o->service_set) {
      checks.emplace_back(o->service, o->service.empty() ? "liveness" : o->service);
    } else {
      checks = {{"", "liveness"}, {"vlmhrl.v1.SubgoalService", "readiness"}};
    }
    bool all_serving = true;
    std::string json;  // one document: {"serving": ..., "checks": [...]}
    for (const auto& [service, label] : checks) {
      Health h = Health::kUnknown;
      const grpc::Status st = client.health(service, &h);
      if (!st.ok() && st.error_code() != grpc::StatusCode::NOT_FOUND) return fail(ctx.io, st);
      if (st.error_code() == grpc::StatusCode::NOT_FOUND) h = Health::kServiceUnknown;
      all_serving = all_serving && h == Health::kServing;
      if (ctx.json) {
        json += std::string(json.empty() ? "" : ",") + "{\"check\":\"" + label +
                "\",\"service\":\"" + service + "\",\"status\":\"" + health_name(h) + "\"}";
      } else {
        ctx.io.out << label << ": " << health_name(h) << "\n";
      }
    }
    if (ctx.json) {
      ctx.io.out << "{\"serving\":" << (all_serving ? "true" : "false") << ",\"checks\":[" << json
                 << "]}\n";
    }
    return all_serving ? 0 : 1;
  };
  return c;
}

}  // namespace vlmhrl::client::cli
