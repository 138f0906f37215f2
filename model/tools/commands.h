// Subcommands of the vlmhrl-model tool; each file registers one on the app.
#pragma once

namespace CLI {
class App;
}

namespace vlmhrl::model::tools {

void add_tokenize_command(CLI::App& app);
void add_detokenize_command(CLI::App& app);
void add_gpt2_command(CLI::App& app);
void add_gpt2_init_command(CLI::App& app);
void add_inspect_command(CLI::App& app);
void add_pretrain_command(CLI::App& app);
// Defined in agent/tools/ (it reads histories); present when agent/ is built.
void add_flamingo_command(CLI::App& app);

}  // namespace vlmhrl::model::tools
