// Gpt2Config presets, validation and the Hugging Face config.json mapping.
#include <charconv>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <stdexcept>

#include "vlmhrl/model/gpt2.h"

namespace vlmhrl::model {
namespace {

// The shortest decimal that reads back as the same float (1e-05, not 9.99999974e-06).
double json_number(float v) {
  char buf[32];
  const auto r = std::to_chars(buf, buf + sizeof buf, v);
  return std::stod(std::string(buf, r.ptr));
}

}  // namespace

Gpt2Config Gpt2Config::distilgpt2() {
  return Gpt2Config{};
}

Gpt2Config Gpt2Config::small() {
  Gpt2Config c;
  c.n_layer = 4;
  c.n_embd = 256;
  c.n_head = 4;
  return c;
}

Gpt2Config Gpt2Config::preset(std::string_view name) {
  if (name == "distilgpt2") return distilgpt2();
  if (name == "small") return small();
  throw std::invalid_argument("gpt2: unknown preset \"" + std::string(name) +
                              "\" (expected distilgpt2 or small)");
}

void Gpt2Config::validate() const {
  const auto positive = [](const char* field, int v) {
    if (v <= 0)
      throw std::invalid_argument(std::string("gpt2 config: ") + field + " must be positive, got " +
                                  std::to_string(v));
  };
  positive("n_layer", n_layer);
  positive("n_embd", n_embd);
  positive("n_head", n_head);
  positive("vocab_size", vocab_size);
  positive("n_positions", n_positions);
  if (n_inner < 0)
    throw std::invalid_argument("gpt2 config: n_inner must be >= 0 (0 = 4*n_embd), got " +
                                std::to_string(n_inner));
  if (n_embd % n_head != 0)
    throw std::invalid_argument("gpt2 config: n_embd " + std::to_string(n_embd) +
                                " is not a multiple of n_head " + std::to_string(n_head));
  if (!(layer_norm_epsilon > 0.0f))
    throw std::invalid_argument("gpt2 config: layer_norm_epsilon must be positive");
  const auto prob = [](const char* field, float p) {
    if (!(p >= 0.0f && p < 1.0f))
      throw std::invalid_argument(std::string("gpt2 config: ") + field +
                                  " must be in [0, 1), got " + std::to_string(p));
  };
  prob("embd_pdrop", embd_pdrop);
  prob("resid_pdrop", resid_pdrop);
  prob("attn_pdrop", attn_pdrop);
}

int64_t Gpt2Config::num_parameters() const {
  const int64_t C = n_embd, I = inner();
  const int64_t per_block =
      2 * C + (C * 3 * C + 3 * C) + (C * C + C) + 2 * C + (C * I + I) + (I * C + C);
  return static_cast<int64_t>(vocab_size) * C + static_cast<int64_t>(n_positions) * C +
         n_layer * per_block + 2 * C;
}

std::string Gpt2Config::to_json() const {
  nlohmann::ordered_json j;
  j["model_type"] = "gpt2";
  j["n_layer"] = n_layer;
  j["n_embd"] = n_embd;
  j["n_head"] = n_head;
  j["vocab_size"] = vocab_size;
  j["n_positions"] = n_positions;
  j["n_ctx"] = n_positions;
  if (n_inner > 0)
    j["n_inner"] = n_inner;
  else
    j["n_inner"] = nullptr;
  j["activation_function"] = "gelu_new";
  j["layer_norm_epsilon"] = json_number(layer_norm_epsilon);
  j["embd_pdrop"] = json_number(embd_pdrop);
  j["resid_pdrop"] = json_number(resid_pdrop);
  j["attn_pdrop"] = json_number(attn_pdrop);
  j["initializer_range"] = json_number(initializer_range);
  return j.dump(2);
}

Gpt2Config Gpt2Config::from_json(std::string_view text) {
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(text);
  } catch (const nlohmann::json::exception& e) {
    throw std::invalid_argument(std::string("gpt2 config: invalid JSON: ") + e.what());
  }
  if (!j.is_object()) throw std::invalid_argument("gpt2 config: not a JSON object");
  Gpt2Config c;
  const auto get_int = [&](const char* key, int& out) {
    const auto it = j.find(key);
    if (it == j.end() || it->is_null()) return;
    if (!it->is_number_integer())
      throw std::invalid_argument(std::string("gpt2 config: \"") + key +
                                  "\" must be an integer, got " + it->dump());
    out = it->get<int>();
  };
  const auto get_float = [&](const char* key, float& out) {
    const auto it = j.find(key);
    if (it == j.end() || it->is_null()) return;
    if (!it->is_number())
      throw std::invalid_argument(std::string("gpt2 config: \"") + key +
                                  "\" must be a number, got " + it->dump());
    out = it->get<float>();
  };
  if (const auto it = j.find("model_type"); it != j.end() && it->is_string()) {
    const std::string t = it->get<std::string>();
    if (t != "gpt2")
      throw std::invalid_argument("gpt2 config: model_type \"" + t + "\" is not gpt2");
  }
  if (const auto it = j.find("activation_function"); it != j.end() && it->is_string()) {
    const std::string a = it->get<std::string>();
    if (a != "gelu_new")
      throw std::invalid_argument("gpt2 config: activation_function \"" + a +
                                  "\" is not supported (only gelu_new)");
  }
  get_int("n_layer", c.n_layer);
  get_int("n_embd", c.n_embd);
  get_int("n_head", c.n_head);
  get_int("vocab_size", c.vocab_size);
  get_int("n_positions", c.n_positions);
  get_int("n_inner", c.n_inner);
  get_float("layer_norm_epsilon", c.layer_norm_epsilon);
  get_float("embd_pdrop", c.embd_pdrop);
  get_float("resid_pdrop", c.resid_pdrop);
  get_float("attn_pdrop", c.attn_pdrop);
  get_float("initializer_range", c.initializer_range);
  return c;
}

Gpt2Config Gpt2Config::from_json_file(const std::filesystem::path& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error("cannot open " + path.string());
  std::stringstream ss;
  ss << in.rdbuf();
  try {
    return from_json(ss.str());
  } catch (const std::invalid_argument& e) {
    throw std::invalid_argument(path.string() + ": " + e.what());
  }
}

}  // namespace vlmhrl::model
