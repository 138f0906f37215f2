// Import of Hugging Face GPT-2 checkpoints, tested on synthetic files written in exactly the
// layout of a distilgpt2 model.safetensors (no real weights can be downloaded here), and our
// own checkpoint format. The forward is compared with the plain double-precision reference
// run on the arrays that were written, not on anything read back by the library.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "gpt2_reference.h"
#include "vlmhrl/model/gpt2.h"
#include "vlmhrl/model/rng.h"
#include "vlmhrl/model/safetensors.h"

namespace vlmhrl::model {
namespace {

namespace fs = std::filesystem;
using testing::ReferenceGpt2;

struct Synthetic {
  int n_layer = 2, n_embd = 24, n_head = 3, vocab = 40, positions = 20;
  ReferenceGpt2 ref;
  // name -> shape, in Hugging Face layout
  std::vector<std::pair<std::string, std::vector<int64_t>>> tensors;

  Synthetic() {
    const int64_t C = n_embd, I = 4 * C;
    tensors = {{"wte.weight", {vocab, C}}, {"wpe.weight", {positions, C}}};
    for (int l = 0; l < n_layer; ++l) {
      const std::string h = "h." + std::to_string(l) + ".";
      for (auto& t : std::vector<std::pair<std::string, std::vector<int64_t>>>{
               {h + "ln_1.weight", {C}},
               {h + "ln_1.bias", {C}},
               {h + "attn.c_attn.weight", {C, 3 * C}},
               {h + "attn.c_attn.bias", {3 * C}},
               {h + "attn.c_proj.weight", {C, C}},
               {h + "attn.c_proj.bias", {C}},
               {h + "ln_2.weight", {C}},
               {h + "ln_2.bias", {C}},
               {h + "mlp.c_fc.weight", {C, I}},
               {h + "mlp.c_fc.bias", {I}},
               {h + "mlp.c_proj.weight", {I, C}},
               {h + "mlp.c_proj.bias", {C}}})
        tensors.push_back(t);
    }
    tensors.push_back({"ln_f.weight", {C}});
    tensors.push_back({"ln_f.bias", {C}});
    Rng rng(2024);
    ref.n_layer = n_layer;
    ref.n_embd = n_embd;
    ref.n_head = n_head;
    ref.n_inner = 4 * n_embd;
    for (const auto& [name, shape] : tensors) {
      int64_t n = 1;
      for (auto d : shape) n *= d;
      std::vector<float> v(n);
      const bool gain =
          name.ends_with("ln_1.weight") || name.ends_with("ln_2.weight") || name == "ln_f.weight";
      for (auto& x : v) x = (gain ? 1.0f : 0.0f) + rng.uniform(-0.3f, 0.3f);
      ref.w[name] = std::move(v);
    }
  }

  // Writes the file as Hugging Face does: optional "transformer." prefix, the attention
  // mask buffers and the tied lm_head copy.
  void write(const fs::path& path, bool prefix, Dtype dtype = Dtype::kF32,
             bool with_buffers = true) const {
    SafetensorsWriter w;
    w.set_metadata("format", "pt");
    const std::string p = prefix ? "transformer." : "";
    for (const auto& [name, shape] : tensors) w.add_f32_as(p + name, dtype, shape, ref.w.at(name));
    if (with_buffers) {
      std::vector<float> mask(static_cast<size_t>(positions) * positions);
      for (int i = 0; i < positions; ++i)
        for (int j = 0; j <= i; ++j) mask[i * positions + j] = 1.0f;
      const float masked_bias = -1e4f;
      for (int l = 0; l < n_layer; ++l) {
        const std::string h = p + "h." + std::to_string(l) + ".";
        w.add_f32_as(h + "attn.bias", dtype, {1, 1, positions, positions}, mask);
        w.add_f32_as(h + "attn.masked_bias", dtype, {}, std::span<const float>(&masked_bias, 1));
      }
      w.add_f32_as("lm_head.weight", dtype, {vocab, n_embd}, ref.w.at("wte.weight"));
    }
    w.write(path);
  }

  std::string hf_config_json() const {
    return "{\"activation_function\": \"gelu_new\", \"model_type\": \"gpt2\", \"n_head\": " +
           std::to_string(n_head) +
           ", \"n_layer\": 99, \"n_embd\": 1, \"attn_pdrop\": 0.1, \"n_inner\": null}";
  }
};

class Gpt2ImportTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("vlmhrl_gpt2_import_" +
            std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()));
    fs::create_directories(dir_);
    std::ofstream(dir_ / "config.json") << syn_.hf_config_json();
  }
  void TearDown() override { fs::remove_all(dir_); }

  // Loads the file into a fresh model and returns max |hidden - reference| and
  // max |logits - reference logits|.
  std::pair<double, double> import_and_compare(const fs::path& file_path) {
    const auto file = SafetensorsFile::open(file_path);
    const Gpt2Config c = gpt2_config_from_checkpoint(file, dir_ / "config.json");
    EXPECT_EQ(c.n_layer, syn_.n_layer);  // from the tensors, not the JSON's 99
    EXPECT_EQ(c.n_embd, syn_.n_embd);
    EXPECT_EQ(c.n_head, syn_.n_head);
    EXPECT_EQ(c.vocab_size, syn_.vocab);
    EXPECT_EQ(c.n_positions, syn_.positions);
    EXPECT_EQ(c.inner(), 4 * syn_.n_embd);
    Gpt2 m(c);
    const auto report = load_gpt2_weights(file, m);
    EXPECT_EQ(report.loaded, static_cast<int>(syn_.tensors.size()));
    const std::vector<int32_t> ids = {3, 17, 0, 39, 22, 5, 5, 11, 30, 1, 8, 19};
    Arena arena;
    Gpt2Pass pass;
    const TensorView h = m.forward(pass, ids, arena);
    const auto expect = syn_.ref.forward(std::vector<int>(ids.begin(), ids.end()));
    double err = 0;
    for (size_t i = 0; i < expect.size(); ++i) err = std::max(err, std::abs(h.data[i] - expect[i]));
    std::vector<float> logits(ids.size() * syn_.vocab);
    m.logits(TensorView(logits.data(), {static_cast<int64_t>(ids.size()), syn_.vocab}), h);
    const auto expect_logits = syn_.ref.logits(expect, static_cast<int>(ids.size()), syn_.vocab);
    double lerr = 0;
    for (size_t i = 0; i < logits.size(); ++i)
      lerr = std::max(lerr, std::abs(logits[i] - expect_logits[i]));
    return {err, lerr};
  }

  // Expects import to fail with a message containing `needle`.
  void expect_import_error(const fs::path& p, const std::string& needle) {
    try {
      const auto file = SafetensorsFile::open(p);
      Gpt2 m(gpt2_config_from_checkpoint(file, dir_ / "config.json"));
      load_gpt2_weights(file, m);
      ADD_FAILURE() << "import succeeded, expected an error containing " << needle;
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    }
  }

  Synthetic syn_;
  fs::path dir_;
};

TEST_F(Gpt2ImportTest, HuggingFaceLayoutWithPrefix) {
  syn_.write(dir_ / "model.safetensors", true);
  const auto [err, lerr] = import_and_compare(dir_ / "model.safetensors");
  EXPECT_LT(err, 2e-5);
  EXPECT_LT(lerr, 1e-4);
  const auto file = SafetensorsFile::open(dir_ / "model.safetensors");
  Gpt2 m(gpt2_config_from_checkpoint(file, dir_ / "config.json"));
  const auto report = load_gpt2_weights(file, m);
  EXPECT_EQ(report.ignored.size(), 2u * syn_.n_layer + 1);  // attn.bias, masked_bias, lm_head
}

TEST_F(Gpt2ImportTest, HuggingFaceLayoutWithoutPrefix) {
  syn_.write(dir_ / "model.safetensors", false);
  const auto [err, lerr] = import_and_compare(dir_ / "model.safetensors");
  EXPECT_LT(err, 2e-5);
  EXPECT_LT(lerr, 1e-4);
}

TEST_F(Gpt2ImportTest, HalfPrecisionFiles) {
  // The reference keeps the float32 values, so the error is the rounding of the weights.
  syn_.write(dir_ / "bf16.safetensors", false, Dtype::kBF16);
  EXPECT_LT(import_and_compare(dir_ / "bf16.safetensors").first, 0.1);
  syn_.write(dir_ / "f16.safetensors", true, Dtype::kF16);
  EXPECT_LT(import_and_compare(dir_ / "f16.safetensors").first, 0.02);
}

TEST_F(Gpt2ImportTest, RejectsMismatches) {
  // Missing tensor.
  {
    Synthetic s = syn_;
    s.tensors.erase(s.tensors.begin() + 5);  // h.0.attn.c_attn.bias
    s.write(dir_ / "missing.safetensors", true);
    expect_import_error(dir_ / "missing.safetensors", "missing tensor \"h.0.attn.c_attn.bias\"");
  }
  // nn.Linear layout (transposed) instead of Conv1D.
  {
    Synthetic s = syn_;
    for (auto& [name, shape] : s.tensors)
      if (name == "h.1.attn.c_attn.weight") std::swap(shape[0], shape[1]);
    s.write(dir_ / "transposed.safetensors", false);
    expect_import_error(dir_ / "transposed.safetensors",
                        "\"h.1.attn.c_attn.weight\" has shape [72,24], the model expects [24,72]");
  }
  // Integer dtype for a weight.
  {
    SafetensorsWriter w;
    for (const auto& [name, shape] : syn_.tensors) {
      if (name == "ln_f.bias") {
        std::vector<int32_t> z(syn_.n_embd, 0);
        w.add_i32(name, shape, z);
      } else {
        w.add_f32(name, shape, syn_.ref.w.at(name));
      }
    }
    w.write(dir_ / "int.safetensors");
    expect_import_error(dir_ / "int.safetensors", "\"ln_f.bias\" has dtype I32");
  }
  // A tensor that is not a GPT-2 parameter.
  {
    SafetensorsWriter w;
    for (const auto& [name, shape] : syn_.tensors) w.add_f32(name, shape, syn_.ref.w.at(name));
    const float x = 1.0f;
    w.add_f32("transformer.h.0.attn.extra", {1}, std::span<const float>(&x, 1));
    w.write(dir_ / "extra.safetensors");
    expect_import_error(dir_ / "extra.safetensors",
                        "unexpected tensor \"transformer.h.0.attn.extra\"");
  }
  // Both with and without the prefix.
  {
    SafetensorsWriter w;
    for (const auto& [name, shape] : syn_.tensors) w.add_f32(name, shape, syn_.ref.w.at(name));
    w.add_f32("transformer.wpe.weight", {syn_.positions, syn_.n_embd}, syn_.ref.w.at("wpe.weight"));
    w.write(dir_ / "dup.safetensors");
    expect_import_error(dir_ / "dup.safetensors", "\"wpe.weight\" appears twice");
  }
  // A model of a different size.
  {
    syn_.write(dir_ / "model.safetensors", true);
    const auto file = SafetensorsFile::open(dir_ / "model.safetensors");
    Gpt2Config other = gpt2_config_from_checkpoint(file, dir_ / "config.json");
    other.n_embd = 48;
    other.n_head = 4;
    Gpt2 m(other);
    EXPECT_THROW(load_gpt2_weights(file, m), std::runtime_error);
  }
  // No config anywhere.
  {
    syn_.write(dir_ / "model.safetensors", true);
    const auto file = SafetensorsFile::open(dir_ / "model.safetensors");
    EXPECT_THROW(gpt2_config_from_checkpoint(file), std::runtime_error);
  }
}

TEST_F(Gpt2ImportTest, OwnCheckpointRoundTrip) {
  syn_.write(dir_ / "model.safetensors", true);
  const auto hf = SafetensorsFile::open(dir_ / "model.safetensors");
  Gpt2 a(gpt2_config_from_checkpoint(hf, dir_ / "config.json"));
  load_gpt2_weights(hf, a);
  save_gpt2(dir_ / "ours.safetensors", a);
  // Our files carry the config: no config.json needed.
  const auto ours = SafetensorsFile::open(dir_ / "ours.safetensors");
  EXPECT_EQ(ours.metadata().at("format"), "vlmhrl-gpt2");
  const Gpt2Config c = gpt2_config_from_checkpoint(ours);
  EXPECT_EQ(c, a.config());
  Gpt2 b(c);
  EXPECT_EQ(load_gpt2_weights(ours, b).loaded, static_cast<int>(syn_.tensors.size()));
  EXPECT_EQ(std::vector<float>(a.params().data(), a.params().data() + a.params().size()),
            std::vector<float>(b.params().data(), b.params().data() + b.params().size()));
  // A model registered under a prefix saves HF names and loads back.
  ParamStore store;
  Gpt2 prefixed(c, store, "lm.");
  store.finalize();
  load_gpt2_weights(ours, prefixed);
  save_gpt2(dir_ / "prefixed.safetensors", prefixed);
  EXPECT_NE(SafetensorsFile::open(dir_ / "prefixed.safetensors").find("wte.weight"), nullptr);
}

}  // namespace
}  // namespace vlmhrl::model
