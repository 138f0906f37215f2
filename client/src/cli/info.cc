// vlmhrl info: describe the server (tasks, skills, model, limits).
#include "command.h"

namespace vlmhrl::client::cli {

Command add_info_command(CLI::App& app) {
  Command c;
  c.app = app.add_subcommand("info", "describe the server");
  c.run = [](Client& client, const Context& ctx) {
    v1::ServerInfo si;
    const grpc::Status st = client.info(&si);
    if (!st.ok()) return fail(ctx.io, st);
    std::ostream& out = ctx.io.out;
    if (ctx.json) {
      out << to_json(si);
      return 0;
    }
    out << "vlmhrl " << si.version() << " (" << si.source_revision() << ")  policy v"
        << si.policy_version() << "  model "
        << (si.model().preset().empty()
                ? std::string("none (baseline policy)")
                : si.model().preset() + ", " + std::to_string(si.model().parameters()) +
                      " parameters")
        << (si.admin_token_required() ? "  admin token required" : "") << "\n";
    for (const auto& t : si.tasks()) {
      out << "task " << t.name() << "  policy v" << t.policy_version();
      const auto& o = t.observations();
      std::string reads;
      if (o.symbolic()) reads = "symbolic grids";
      if (o.images()) {
        reads += std::string(reads.empty() ? "" : ", ") + "images (PNG, JPEG, RAW_RGB; " +
                 (o.image_width() == 0
                      ? std::string("any size")
                      : std::to_string(o.image_width()) + "x" + std::to_string(o.image_height())) +
                 ")";
      }
      out << "  reads " << (reads.empty() ? std::string("nothing") : reads) << "\n";
      if (t.declared()) {
        out << "  declared: its own model (" << t.model().preset() << ", " << t.model().parameters()
            << " parameters), history "
            << (t.history_mode() == v1::HISTORY_MODE_FULL ? "full" : "abstract")
            << ", trained from reports only\n";
        std::string goals;
        for (const auto& g : t.goals()) goals += (goals.empty() ? "\"" : ", \"") + g + "\"";
        out << "  goals: " << (goals.empty() ? std::string("any") : goals) << "\n";
      }
      for (const auto& s : t.subgoals()) {
        out << "  " << s.id() << "  " << s.text() << "  (" << s.skill() << ")\n";
      }
    }
    if (si.skills().empty()) out << "skills: none loaded\n";
    for (const auto& k : si.skills()) {
      out << "skill " << k.name() << "  " << k.level() << "  success " << k.success_rate() << "\n";
    }
    const auto& l = si.limits();
    out << "limits: receive " << l.max_receive_message_bytes() << " B, send "
        << l.max_send_message_bytes() << " B, queue " << l.max_queue_depth() << ", batch "
        << l.max_batch_size() << " within " << l.max_batch_delay_us() << " us, deadline "
        << l.default_deadline_ms() << " ms, idle " << l.episode_idle_timeout_s() << " s\n";
    return 0;
  };
  return c;
}

}  // namespace vlmhrl::client::cli
