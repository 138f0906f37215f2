// GPT-2 / DistilGPT2 (docs/design/gpt2.md): config, parameters under Hugging Face names, forward
// and backward over one sequence, per-block entry points (so Flamingo can run gated cross-attention
// between blocks), tied-embedding logits, and a key/value cache for incremental processing.
//
// Shapes: T tokens, C = n_embd, NH heads, V = vocab_size. Linear weights keep the Hugging Face
// Conv1D layout [in, out] (y = x W + b), so checkpoints load without transposes.
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "vlmhrl/model/arena.h"
#include "vlmhrl/model/params.h"
#include "vlmhrl/model/rng.h"
#include "vlmhrl/model/tensor.h"

namespace vlmhrl::model {

class SafetensorsFile;

struct Gpt2Config {
  int n_layer = 6;
  int n_embd = 768;
  int n_head = 12;
  int vocab_size = 50257;
  int n_positions = 1024;
  int n_inner = 0;  // MLP width; 0 means 4 * n_embd (Hugging Face's null)
  float layer_norm_epsilon = 1e-5f;
  // Dropout is applied only in passes with train = true. Attention-probability dropout is not
  // implemented: a train pass with attn_pdrop > 0 throws (inference ignores it, so Hugging
  // Face configs with 0.1 load); embedding and residual dropout are implemented.
  float embd_pdrop = 0.0f;
  float resid_pdrop = 0.0f;
  float attn_pdrop = 0.0f;
  float initializer_range = 0.02f;

  // DistilGPT2 (6 blocks, 768 wide, 12 heads), dropout off (docs/design/flamingo.md §3.7; our
  // choice).
  static Gpt2Config distilgpt2();
  // The CPU default: 4 blocks, 256 wide, 4 heads of 64, GPT-2 vocabulary and positions.
  static Gpt2Config small();
  // "distilgpt2" or "small"; throws std::invalid_argument otherwise.
  static Gpt2Config preset(std::string_view name);

  int head_dim() const { return n_embd / n_head; }
  int inner() const { return n_inner > 0 ? n_inner : 4 * n_embd; }
  // Throws std::invalid_argument naming the field and value.
  void validate() const;
  int64_t num_parameters() const;

  // Hugging Face config.json keys (model_type "gpt2", n_layer, n_embd, n_head, n_positions,
  // vocab_size, n_inner, layer_norm_epsilon, activation_function "gelu_new", *_pdrop,
  // initializer_range). from_json accepts a Hugging Face config.json; missing keys keep the
  // distilgpt2 values; a different activation function is rejected.
  std::string to_json() const;
  static Gpt2Config from_json(std::string_view json);
  static Gpt2Config from_json_file(const std::filesystem::path& path);
  bool operator==(const Gpt2Config&) const = default;
};

// Caches of one forward pass over one sequence, kept for the backward pass. Views point into
// the arena given to the forward calls; the arena must not be reset before backward is done.
struct Gpt2Pass {
  bool train = false;  // enables dropout (when the config has any)
  uint64_t dropout_seed = 0;
  int64_t T = 0;
  int64_t pos0 = 0;  // position of the first token
  std::vector<int32_t> ids;

  struct Block {
    TensorView x;  // block input [T,C] (the caller's view)
    TensorView ln1, ln1_mean, ln1_rstd, qkv, att, atty;
    TensorView attn_mask;  // resid dropout mask after c_proj (empty without dropout)
    TensorView h1;         // x + attention branch [T,C]
    TensorView ln2, ln2_mean, ln2_rstd, fc, fc_gelu, fc_tanh;  // fc_tanh: the GELU's tanh
    TensorView mlp_mask;
    TensorView out;  // [T,C]
  };
  std::vector<Block> blocks;  // n_layer entries, filled by block()
  TensorView embd_mask;
  TensorView lnf_in, lnf, lnf_mean, lnf_rstd;
};

// Key/value cache of one sequence for incremental processing: per block, rows
// [0, length) hold k | v ([capacity, 2C] per block).
struct Gpt2KvCache {
  int64_t capacity = 0;         // most tokens it may hold
  int64_t length = 0;           // tokens already processed
  std::vector<FloatBuffer> kv;  // per block: [rows >= length, 2C] (k | v), grown on demand
  // Scratch reused between calls (grow-only).
  std::vector<int32_t> key_begin, key_end;
  void reset() { length = 0; }
};

class Gpt2 {
 public:
  // Owns its parameters: registers them in its own store and finalizes it (zero-filled;
  // call init_random or load weights).
  explicit Gpt2(const Gpt2Config& config);
  // Registers the parameters in an external store under `prefix` (e.g. "lm.") followed by the
  // Hugging Face names; the caller finalizes the store before any other call.
  Gpt2(const Gpt2Config& config, ParamStore& store, std::string prefix);
  Gpt2(const Gpt2&) = delete;
  Gpt2& operator=(const Gpt2&) = delete;
  Gpt2(Gpt2&&) noexcept;
  ~Gpt2();

  const Gpt2Config& config() const { return config_; }
  ParamStore& params() { return *store_; }
  const std::string& prefix() const { return prefix_; }
  // Hugging Face names of the parameters ("wte.weight", "h.0.attn.c_attn.weight", ...),
  // without the prefix, in registration order.
  std::vector<std::string> param_names() const;

  // Hugging Face random initialisation (docs/design/gpt2.md §4.5).
  void init_random(Rng& rng);

  // ---- full-sequence forward and backward ------------------------------------------------
  // hidden [T,C] after ln_f. T <= n_positions; ids in [0, V).
  TensorView forward(Gpt2Pass& pass, std::span<const int32_t> ids, Arena& arena) const;
  // dhidden [T,C] -> parameter gradients, accumulated (+=) into params().grad(); frozen
  // parameters are skipped. Zero the gradients first (params().zero_grad()).
  void backward(Gpt2Pass& pass, TensorView dhidden, Arena& arena);

  // ---- per-block entry points (Flamingo interleaving) ------------------------------------
  // h0 [T,C] = wte[ids] + wpe[pos0 .. pos0+T) (then embedding dropout in train passes).
  TensorView embed(Gpt2Pass& pass, std::span<const int32_t> ids, Arena& arena,
                   int64_t pos0 = 0) const;
  // Block i on x [T,C] (x must stay valid until the backward); returns its output [T,C].
  TensorView block(int i, Gpt2Pass& pass, TensorView x, Arena& arena) const;
  TensorView final_ln(Gpt2Pass& pass, TensorView x, Arena& arena) const;
  // Backward counterparts: take the gradient of the step's output, return a fresh gradient
  // of its input (from the arena), and accumulate parameter gradients.
  TensorView final_ln_backward(Gpt2Pass& pass, TensorView dout, Arena& arena);
  TensorView block_backward(int i, Gpt2Pass& pass, TensorView dout, Arena& arena);
  void embed_backward(Gpt2Pass& pass, TensorView dh0, Arena& arena);

  // ---- language-model head --------------------------------------------------------------
  // logits [T,V] = hidden [T,C] wte^T (tied head, no bias).
  void logits(TensorView out, TensorView hidden) const;
  // dhidden [T,C] += dlogits [T,V] wte; the tied embedding's gradient += dlogits^T hidden.
  void logits_backward(TensorView dhidden, TensorView dlogits, TensorView hidden);

  // ---- incremental processing with a key/value cache -------------------------------------
  Gpt2KvCache make_kv_cache(int64_t capacity) const;
  // Processes ids at positions cache.length .. cache.length+Tn and appends them to the
  // cache; returns their hidden states [Tn,C] after ln_f. Equal (to float rounding) to the
  // corresponding rows of a full forward over all tokens so far.
  TensorView forward_cached(Gpt2KvCache& cache, std::span<const int32_t> ids, Arena& arena) const;
  // Per-block form: embed_cached (positions from cache.length), then block_cached for every
  // block in order (hooks may run between blocks), then commit(cache, Tn), then
  // final_ln_inference. None of them keeps caches for a backward pass.
  TensorView embed_cached(const Gpt2KvCache& cache, std::span<const int32_t> ids,
                          Arena& arena) const;
  TensorView final_ln_inference(TensorView x, Arena& arena) const;
  // Block i on the new tokens' x [Tn,C], attending to the cache plus themselves.
  TensorView block_cached(int i, Gpt2KvCache& cache, TensorView x, Arena& arena) const;
  static void commit(Gpt2KvCache& cache, int64_t tokens) { cache.length += tokens; }

 private:
  struct Ids;
  void register_params();
  // h [T,C] = wte[ids] + wpe[pos0 ..], after checking ids and positions.
  void embed_into(TensorView h, std::span<const int32_t> ids, int64_t pos0) const;
  TensorView value(int id) const { return store_->value(id); }

  Gpt2Config config_;
  std::unique_ptr<ParamStore> owned_;
  ParamStore* store_ = nullptr;
  std::string prefix_;
  std::unique_ptr<Ids> ids_;
};

// ---- checkpoints -----------------------------------------------------------------------

// Our checkpoints: the parameters under their Hugging Face names (without the store prefix)
// and the config as JSON in __metadata__["config"] (plus "format": "vlmhrl-gpt2").
void save_gpt2(const std::filesystem::path& path, Gpt2& model);

// Config of a checkpoint: __metadata__["config"] when present; else the sizes inferred from
// tensor shapes with n_head from `hf_config_json` (a Hugging Face config.json, required then).
Gpt2Config gpt2_config_from_checkpoint(const SafetensorsFile& file,
                                       const std::filesystem::path& hf_config_json = {});

struct Gpt2ImportReport {
  int loaded = 0;
  std::vector<std::string> ignored;  // lm_head.weight, h.N.attn.bias, h.N.attn.masked_bias
};
// Loads a Hugging Face GPT-2 / DistilGPT2 model.safetensors (or one of ours): names with or
// without "transformer.", Conv1D weights [in,out], F32/F16/BF16. Throws naming the tensor on
// a missing tensor, an unknown tensor, a shape or a dtype that does not match the model.
Gpt2ImportReport load_gpt2_weights(const SafetensorsFile& file, Gpt2& model);

}  // namespace vlmhrl::model
