// vlmhrl-model: inspection tool for the model module (tokenizer, GPT-2, the Flamingo policy,
// checkpoints).
// Results go to stdout, diagnostics to stderr; exit status 1 on errors.
#include <CLI/CLI.hpp>
#include <exception>
#include <iostream>

#include "commands.h"

int main(int argc, char** argv) {
  CLI::App app{"vlmhrl-model: tokenizer, GPT-2 and checkpoint inspection"};
  app.require_subcommand(1);
  vlmhrl::model::tools::add_tokenize_command(app);
  vlmhrl::model::tools::add_detokenize_command(app);
  vlmhrl::model::tools::add_gpt2_command(app);
  vlmhrl::model::tools::add_gpt2_init_command(app);
  vlmhrl::model::tools::add_inspect_command(app);
  vlmhrl::model::tools::add_pretrain_command(app);
#ifdef VLMHRL_MODEL_FLAMINGO_COMMAND
  vlmhrl::model::tools::add_flamingo_command(app);
#endif
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const std::exception& e) {
    std::cerr << "vlmhrl-model: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
