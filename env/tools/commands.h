// Subcommands of vlmhrl-env: each file under tools/ registers one.
#pragma once

namespace CLI {
class App;
}

namespace vlmhrl::env::tools {

void register_replay_command(CLI::App& app);
void register_dump_command(CLI::App& app);
void register_bench_command(CLI::App& app);
void register_expert_eval_command(CLI::App& app);
void register_render_command(CLI::App& app);

}  // namespace vlmhrl::env::tools
