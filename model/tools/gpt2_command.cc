// vlmhrl-model gpt2 --checkpoint F.safetensors [--config config.json] --ids 464,2068,...
// Prints one JSON object: {"config": {...}, "ids": [...], "hidden": [[C floats] per position]
// (after ln_f), "logits": [[V floats] per position] (tied embedding)}.
// The config is --config, else config.json beside the checkpoint, else the checkpoint's
// __metadata__["config"] (our own files); tensor shapes override the JSON's sizes.
#include <CLI/CLI.hpp>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "commands.h"
#include "ids_option.h"
#include "vlmhrl/model/bpe_tokenizer.h"
#include "vlmhrl/model/gpt2.h"
#include "vlmhrl/model/safetensors.h"

namespace vlmhrl::model::tools {
namespace {

void print_rows(std::string& out, const float* data, int64_t rows, int64_t cols) {
  char buf[32];
  out += '[';
  for (int64_t r = 0; r < rows; ++r) {
    out += r ? ",\n  [" : "\n  [";
    for (int64_t c = 0; c < cols; ++c) {
      std::snprintf(buf, sizeof buf, c ? ",%.9g" : "%.9g", data[r * cols + c]);
      out += buf;
    }
    out += ']';
  }
  out += "\n ]";
}

}  // namespace

void add_gpt2_command(CLI::App& app) {
  struct Options {
    std::string checkpoint, config, ids, text;
    bool no_logits = false;
  };
  auto opt = std::make_shared<Options>();
  CLI::App* cmd = app.add_subcommand(
      "gpt2", "Run GPT-2 on token ids; print JSON with hidden states and logits per position");
  cmd->add_option("--checkpoint", opt->checkpoint, "model.safetensors (Hugging Face or ours)")
      ->required();
  cmd->add_option("--config", opt->config,
                  "Hugging Face config.json (default: config.json beside the checkpoint, else "
                  "the checkpoint's metadata)");
  auto* ids = cmd->add_option("--ids", opt->ids, "token ids, e.g. 464,2068,7586");
  auto* text = cmd->add_option("--text", opt->text, "text to tokenize instead of --ids");
  ids->excludes(text);
  cmd->add_flag("--no-logits", opt->no_logits, "omit the logits");
  cmd->callback([opt]() {
    std::vector<int32_t> tokens;
    if (!opt->text.empty())
      tokens = BpeTokenizer::from_default_dir().encode(opt->text);
    else
      tokens = parse_ids(opt->ids);
    if (tokens.empty()) throw std::invalid_argument("give --ids or --text");
    const std::filesystem::path ckpt = opt->checkpoint;
    std::filesystem::path config = opt->config;
    if (config.empty() && std::filesystem::exists(ckpt.parent_path() / "config.json"))
      config = ckpt.parent_path() / "config.json";
    const auto file = SafetensorsFile::open(ckpt);
    const Gpt2Config c = gpt2_config_from_checkpoint(file, config);
    std::cerr << "gpt2: " << c.n_layer << " blocks, " << c.n_embd << " wide, " << c.n_head
              << " heads, vocab " << c.vocab_size << (config.empty() ? "" : "; config ")
              << config.string() << "\n";
    Gpt2 model(c);
    const auto report = load_gpt2_weights(file, model);
    std::cerr << "gpt2: loaded " << report.loaded << " tensors, ignored " << report.ignored.size()
              << "\n";
    Arena arena;
    Gpt2Pass pass;
    const TensorView h = model.forward(pass, tokens, arena);
    const int64_t T = h.dim(0);
    std::string out = "{\"config\": " + nlohmann::json::parse(c.to_json()).dump() +
                      ",\n \"ids\": " + nlohmann::json(tokens).dump() + ",\n \"hidden\": ";
    print_rows(out, h.data, T, c.n_embd);
    if (!opt->no_logits) {
      TensorView logits = arena.alloc({T, c.vocab_size});
      model.logits(logits, h);
      out += ",\n \"logits\": ";
      print_rows(out, logits.data, T, c.vocab_size);
    }
    out += "}\n";
    std::cout << out;
  });
}

}  // namespace vlmhrl::model::tools
