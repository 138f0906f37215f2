// vlmhrl-model flamingo --checkpoint F --history FILE.json: the high-level policy on one
// history in the wire contract's JSON form; prints the actor's logits over the subgoal
// vocabulary and the value as JSON (agent/include/vlmhrl/agent/inspect.h has the format).
// Built into vlmhrl-model by agent/CMakeLists.txt: it needs the history format of agent/.
#include <CLI/CLI.hpp>
#include <fstream>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <string>

#include "commands.h"  // model/tools/: the subcommands of vlmhrl-model
#include "vlmhrl/agent/inspect.h"
#include "vlmhrl/agent/trainer.h"

namespace vlmhrl::model::tools {

void add_flamingo_command(CLI::App& app) {
  struct Options {
    std::string checkpoint, preset = "small", history, mode = "abstract", assets;
    std::uint64_t seed = 1;
  };
  auto opt = std::make_shared<Options>();
  CLI::App* cmd = app.add_subcommand(
      "flamingo",
      "Run the high-level policy on a history (the server's JSON form); print the "
      "actor's logits over the subgoal vocabulary and the value as JSON");
  auto* ck = cmd->add_option("--checkpoint", opt->checkpoint, "policy checkpoint (.safetensors)");
  cmd->add_option("--preset", opt->preset,
                  "without --checkpoint: an untrained preset (small, "
                  "distilgpt2)")
      ->excludes(ck);
  cmd->add_option("--seed", opt->seed, "without --checkpoint: the untrained weights' seed");
  cmd->add_option("--history", opt->history,
                  "a ProposeSubgoalRequest or History as protobuf JSON (- for stdin)")
      ->required();
  cmd->add_option("--mode", opt->mode, "abstract or full, when the request sets no history_mode")
      ->check(CLI::IsMember({"abstract", "full"}));
  cmd->add_option("--assets", opt->assets, "GPT-2 tokenizer folder (default: the built-in one)");
  cmd->callback([opt]() {
    std::shared_ptr<const FlamingoPolicy> policy;
    if (!opt->checkpoint.empty()) {
      policy = FlamingoPolicy::from_checkpoint(opt->checkpoint);
    } else {
      agent::HrlTrainConfig c;
      c.lm_preset = opt->preset;
      policy = FlamingoPolicy::create(agent::hrl_model_config(c), "", opt->seed);
    }
    auto tokenizer = std::make_shared<const BpeTokenizer>(
        opt->assets.empty() ? BpeTokenizer::from_default_dir()
                            : BpeTokenizer::from_dir(opt->assets));
    nlohmann::json input;
    if (opt->history == "-") {
      input = nlohmann::json::parse(std::cin);
    } else {
      std::ifstream f(opt->history);
      if (!f) throw std::runtime_error("cannot read " + opt->history);
      input = nlohmann::json::parse(f);
    }
    const agent::HistoryMode mode =
        opt->mode == "full" ? agent::HistoryMode::kFull : agent::HistoryMode::kAbstract;
    std::cout << agent::flamingo_forward_json(policy, tokenizer, input, mode).dump() << "\n";
  });
}

}  // namespace vlmhrl::model::tools
