// vlmhrl-model detokenize 15496,995: prints the decoded text (invalid UTF-8 replaced by U+FFFD).
#include <CLI/CLI.hpp>
#include <iostream>
#include <memory>
#include <string>

#include "commands.h"
#include "ids_option.h"
#include "vlmhrl/model/bpe_tokenizer.h"

namespace vlmhrl::model::tools {

void add_detokenize_command(CLI::App& app) {
  struct Options {
    std::string ids, assets;
  };
  auto opt = std::make_shared<Options>();
  CLI::App* cmd = app.add_subcommand("detokenize", "Print the text of GPT-2 token ids");
  cmd->add_option("ids", opt->ids, "token ids separated by commas and/or spaces")->required();
  cmd->add_option("--assets", opt->assets,
                  "folder with encoder.json and vocab.bpe (default: the shipped assets)");
  cmd->callback([opt]() {
    const BpeTokenizer tok = opt->assets.empty() ? BpeTokenizer::from_default_dir()
                                                 : BpeTokenizer::from_dir(opt->assets);
    std::cout << tok.decode(parse_ids(opt->ids)) << "\n";
  });
}

}  // namespace vlmhrl::model::tools
