// vlmhrl-model tokenize "TEXT": prints the GPT-2 token ids of TEXT on one line, separated by
// commas (--sep to change), and nothing else on stdout.
#include <CLI/CLI.hpp>
#include <iostream>
#include <memory>
#include <string>

#include "commands.h"
#include "vlmhrl/model/bpe_tokenizer.h"

namespace vlmhrl::model::tools {

void add_tokenize_command(CLI::App& app) {
  struct Options {
    std::string text, assets, sep = ",";
  };
  auto opt = std::make_shared<Options>();
  CLI::App* cmd = app.add_subcommand(
      "tokenize", "Print the GPT-2 BPE token ids of TEXT (comma-separated, one line)");
  cmd->add_option("text", opt->text, "UTF-8 text")->required();
  cmd->add_option("--assets", opt->assets,
                  "folder with encoder.json and vocab.bpe (default: the shipped assets)");
  cmd->add_option("--sep", opt->sep, "separator between ids (default \",\")");
  cmd->callback([opt]() {
    const BpeTokenizer tok = opt->assets.empty() ? BpeTokenizer::from_default_dir()
                                                 : BpeTokenizer::from_dir(opt->assets);
    const auto ids = tok.encode(opt->text);
    std::string line;
    for (size_t i = 0; i < ids.size(); ++i) {
      if (i) line += opt->sep;
      line += std::to_string(ids[i]);
    }
    std::cout << line << "\n";
    std::cerr << ids.size() << " tokens\n";
  });
}

}  // namespace vlmhrl::model::tools
