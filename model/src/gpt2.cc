// GPT-2 forward and backward on the engine's ops (docs/design/gpt2.md §4.2,
// docs/design/backward.md).
//
// One block, x [T,C] -> out [T,C] (Conv1D weights [in,out]):
//   ln1 = LN_1(x);  qkv = ln1 W_attn + b_attn [T,3C];  atty = causal_attention(qkv) [T,C]
//   h1 = x + drop(atty W_proj + b_proj)
//   ln2 = LN_2(h1);  fc = ln2 W_fc + b_fc [T,I];  g = gelu_new(fc)
//   out = h1 + drop(g W_mproj + b_mproj)
// Backward runs the same steps in reverse; every op accumulates (+=) into its gradients.
#include "vlmhrl/model/gpt2.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <stdexcept>

#include "vlmhrl/model/ops.h"

namespace vlmhrl::model {

struct Gpt2::Ids {
  int wte, wpe, lnf_w, lnf_b;
  struct Block {
    int ln1_w, ln1_b, attn_w, attn_b, proj_w, proj_b, ln2_w, ln2_b, fc_w, fc_b, mproj_w, mproj_b;
  };
  std::vector<Block> blocks;
  std::vector<std::string> names;  // without prefix, registration order
};

Gpt2::Gpt2(const Gpt2Config& config) : config_(config) {
  config_.validate();
  owned_ = std::make_unique<ParamStore>();
  store_ = owned_.get();
  register_params();
  store_->finalize();
}

Gpt2::Gpt2(const Gpt2Config& config, ParamStore& store, std::string prefix)
    : config_(config), store_(&store), prefix_(std::move(prefix)) {
  config_.validate();
  register_params();
}

Gpt2::Gpt2(Gpt2&&) noexcept = default;
Gpt2::~Gpt2() = default;

void Gpt2::register_params() {
  ids_ = std::make_unique<Ids>();
  const int64_t C = config_.n_embd, I = config_.inner();
  const auto add = [&](const std::string& name, std::initializer_list<int64_t> dims) {
    ids_->names.push_back(name);
    return store_->add(prefix_ + name, dims);
  };
  ids_->wte = add("wte.weight", {config_.vocab_size, C});
  ids_->wpe = add("wpe.weight", {config_.n_positions, C});
  for (int l = 0; l < config_.n_layer; ++l) {
    const std::string h = "h." + std::to_string(l) + ".";
    Ids::Block b;
    b.ln1_w = add(h + "ln_1.weight", {C});
    b.ln1_b = add(h + "ln_1.bias", {C});
    b.attn_w = add(h + "attn.c_attn.weight", {C, 3 * C});
    b.attn_b = add(h + "attn.c_attn.bias", {3 * C});
    b.proj_w = add(h + "attn.c_proj.weight", {C, C});
    b.proj_b = add(h + "attn.c_proj.bias", {C});
    b.ln2_w = add(h + "ln_2.weight", {C});
    b.ln2_b = add(h + "ln_2.bias", {C});
    b.fc_w = add(h + "mlp.c_fc.weight", {C, I});
    b.fc_b = add(h + "mlp.c_fc.bias", {I});
    b.mproj_w = add(h + "mlp.c_proj.weight", {I, C});
    b.mproj_b = add(h + "mlp.c_proj.bias", {C});
    ids_->blocks.push_back(b);
  }
  ids_->lnf_w = add("ln_f.weight", {C});
  ids_->lnf_b = add("ln_f.bias", {C});
}

std::vector<std::string> Gpt2::param_names() const {
  return ids_->names;
}

void Gpt2::init_random(Rng& rng) {
  const float std = config_.initializer_range;
  const float proj_std = std / std::sqrt(2.0f * static_cast<float>(config_.n_layer));
  init_normal(value(ids_->wte), rng, 0.0f, std);
  init_normal(value(ids_->wpe), rng, 0.0f, std);
  for (const auto& b : ids_->blocks) {
    init_constant(value(b.ln1_w), 1.0f);
    init_constant(value(b.ln1_b), 0.0f);
    init_normal(value(b.attn_w), rng, 0.0f, std);
    init_constant(value(b.attn_b), 0.0f);
    init_normal(value(b.proj_w), rng, 0.0f, proj_std);
    init_constant(value(b.proj_b), 0.0f);
    init_constant(value(b.ln2_w), 1.0f);
    init_constant(value(b.ln2_b), 0.0f);
    init_normal(value(b.fc_w), rng, 0.0f, std);
    init_constant(value(b.fc_b), 0.0f);
    init_normal(value(b.mproj_w), rng, 0.0f, proj_std);
    init_constant(value(b.mproj_b), 0.0f);
  }
  init_constant(value(ids_->lnf_w), 1.0f);
  init_constant(value(ids_->lnf_b), 0.0f);
}

namespace {

constexpr WeightLayout kConv1D = WeightLayout::kInOut;

uint64_t dropout_stream(uint64_t seed, int layer, int which) {
  uint64_t s = seed ^ (0x9E3779B97F4A7C15ull * static_cast<uint64_t>(3 * (layer + 1) + which));
  return splitmix64(s);
}

void copy_view(TensorView dst, TensorView src) {
  std::memcpy(dst.data, src.data, static_cast<size_t>(src.numel()) * sizeof(float));
}

}  // namespace

// ---- embedding ---------------------------------------------------------------------------

void Gpt2::embed_into(TensorView h, std::span<const int32_t> ids, int64_t pos0) const {
  const int64_t T = static_cast<int64_t>(ids.size());
  if (T == 0) throw std::invalid_argument("gpt2: empty token sequence");
  if (pos0 < 0 || pos0 + T > config_.n_positions)
    throw std::invalid_argument("gpt2: positions [" + std::to_string(pos0) + ", " +
                                std::to_string(pos0 + T) + ") exceed n_positions " +
                                std::to_string(config_.n_positions));
  for (const int32_t id : ids)
    if (id < 0 || id >= config_.vocab_size)
      throw std::invalid_argument("gpt2: token id " + std::to_string(id) +
                                  " is outside the vocabulary [0, " +
                                  std::to_string(config_.vocab_size) + ")");
  embedding_forward(h, ids, value(ids_->wte));
  residual_forward(h, h, value(ids_->wpe).row_range(pos0, pos0 + T));
}

TensorView Gpt2::embed(Gpt2Pass& pass, std::span<const int32_t> ids, Arena& arena,
                       int64_t pos0) const {
  const int64_t T = static_cast<int64_t>(ids.size()), C = config_.n_embd;
  if (T == 0) throw std::invalid_argument("gpt2: empty token sequence");
  TensorView h = arena.alloc({T, C});
  embed_into(h, ids, pos0);
  pass.T = T;
  pass.pos0 = pos0;
  pass.ids.assign(ids.begin(), ids.end());
  pass.blocks.resize(config_.n_layer);
  for (auto& b : pass.blocks) b.out = {};
  pass.lnf = {};
  pass.embd_mask = {};
  if (pass.train && config_.embd_pdrop > 0.0f) {
    pass.embd_mask = arena.alloc({T, C});
    dropout_forward(h, pass.embd_mask, h, config_.embd_pdrop,
                    dropout_stream(pass.dropout_seed, -1, 0));
  }
  return h;
}

void Gpt2::embed_backward(Gpt2Pass& pass, TensorView dh0, Arena& arena) {
  check_shape("gpt2 embed_backward", "dh0", dh0, {pass.T, config_.n_embd});
  if (!pass.embd_mask.empty()) {
    TensorView d = arena.alloc_zero({pass.T, config_.n_embd});
    dropout_backward(d, dh0, pass.embd_mask);
    dh0 = d;
  }
  TensorView dwte = store_->grad(ids_->wte), dwpe = store_->grad(ids_->wpe);
  if (!dwte.empty()) embedding_backward(dwte, dh0, pass.ids);
  if (!dwpe.empty()) residual_backward({}, dwpe.row_range(pass.pos0, pass.pos0 + pass.T), dh0);
}

// ---- one block ---------------------------------------------------------------------------

TensorView Gpt2::block(int i, Gpt2Pass& pass, TensorView x, Arena& arena) const {
  if (i < 0 || i >= config_.n_layer)
    throw std::invalid_argument("gpt2: block index " + std::to_string(i) + " outside [0, " +
                                std::to_string(config_.n_layer) + ")");
  const int64_t T = pass.T, C = config_.n_embd, I = config_.inner();
  check_shape("gpt2 block", "x", x, {T, C});
  if (static_cast<int>(pass.blocks.size()) != config_.n_layer) pass.blocks.resize(config_.n_layer);
  const Ids::Block& p = ids_->blocks[i];
  Gpt2Pass::Block& a = pass.blocks[i];
  const float eps = config_.layer_norm_epsilon;
  const bool drop = pass.train && config_.resid_pdrop > 0.0f;
  if (pass.train && config_.attn_pdrop > 0.0f)
    throw std::invalid_argument("gpt2: attn_pdrop " + std::to_string(config_.attn_pdrop) +
                                " in a train pass: attention dropout is not implemented (set 0)");
  a.x = x;
  a.ln1 = arena.alloc({T, C});
  a.ln1_mean = arena.alloc({T});
  a.ln1_rstd = arena.alloc({T});
  layernorm_forward(a.ln1, a.ln1_mean, a.ln1_rstd, x, value(p.ln1_w), value(p.ln1_b), eps);
  a.qkv = arena.alloc({T, 3 * C});
  linear_forward(a.qkv, a.ln1, value(p.attn_w), value(p.attn_b), kConv1D);
  a.att = arena.alloc({config_.n_head, T, T});
  a.atty = arena.alloc({T, C});
  causal_attention_forward(a.atty, a.att, a.qkv, config_.n_head);
  a.h1 = arena.alloc({T, C});
  linear_forward(a.h1, a.atty, value(p.proj_w), value(p.proj_b), kConv1D);
  a.attn_mask = {};
  if (drop) {
    a.attn_mask = arena.alloc({T, C});
    dropout_forward(a.h1, a.attn_mask, a.h1, config_.resid_pdrop,
                    dropout_stream(pass.dropout_seed, i, 1));
  }
  residual_forward(a.h1, a.h1, x);
  a.ln2 = arena.alloc({T, C});
  a.ln2_mean = arena.alloc({T});
  a.ln2_rstd = arena.alloc({T});
  layernorm_forward(a.ln2, a.ln2_mean, a.ln2_rstd, a.h1, value(p.ln2_w), value(p.ln2_b), eps);
  a.fc = arena.alloc({T, I});
  linear_forward(a.fc, a.ln2, value(p.fc_w), value(p.fc_b), kConv1D);
  a.fc_gelu = arena.alloc({T, I});
  a.fc_tanh = arena.alloc({T, I});
  gelu_forward(a.fc_gelu, a.fc, GeluKind::kTanh, a.fc_tanh);
  a.out = arena.alloc({T, C});
  linear_forward(a.out, a.fc_gelu, value(p.mproj_w), value(p.mproj_b), kConv1D);
  a.mlp_mask = {};
  if (drop) {
    a.mlp_mask = arena.alloc({T, C});
    dropout_forward(a.out, a.mlp_mask, a.out, config_.resid_pdrop,
                    dropout_stream(pass.dropout_seed, i, 2));
  }
  residual_forward(a.out, a.out, a.h1);
  return a.out;
}

TensorView Gpt2::block_backward(int i, Gpt2Pass& pass, TensorView dout, Arena& arena) {
  if (i < 0 || i >= static_cast<int>(pass.blocks.size()) || pass.blocks[i].out.empty())
    throw std::invalid_argument("gpt2: block_backward(" + std::to_string(i) +
                                ") without a forward of that block");
  const int64_t T = pass.T, C = config_.n_embd, I = config_.inner();
  check_shape("gpt2 block_backward", "dout", dout, {T, C});
  const Ids::Block& p = ids_->blocks[i];
  const Gpt2Pass::Block& a = pass.blocks[i];
  ParamStore& s = *store_;
  // out = h1 + drop(mlp): dh1 = dout (+ the LN_2 path below).
  TensorView dh1 = arena.alloc({T, C});
  copy_view(dh1, dout);
  TensorView dmlp = dout;
  if (!a.mlp_mask.empty()) {
    dmlp = arena.alloc_zero({T, C});
    dropout_backward(dmlp, dout, a.mlp_mask);
  }
  // d(fc_gelu), then d(fc) in its place: written, not zeroed and accumulated.
  TensorView dfc = arena.alloc({T, I});
  linear_backward_input_set(dfc, dmlp, value(p.mproj_w), kConv1D);
  linear_backward({}, s.grad(p.mproj_w), s.grad(p.mproj_b), dmlp, a.fc_gelu, value(p.mproj_w),
                  kConv1D);
  gelu_backward_set(dfc, dfc, a.fc, GeluKind::kTanh, a.fc_tanh);
  TensorView dln2 = arena.alloc_zero({T, C});
  linear_backward(dln2, s.grad(p.fc_w), s.grad(p.fc_b), dfc, a.ln2, value(p.fc_w), kConv1D);
  layernorm_backward(dh1, s.grad(p.ln2_w), s.grad(p.ln2_b), dln2, a.h1, value(p.ln2_w), a.ln2_mean,
                     a.ln2_rstd);
  // h1 = x + drop(attn): dx = dh1 (+ the LN_1 path below).
  TensorView dx = arena.alloc({T, C});
  copy_view(dx, dh1);
  TensorView dattn = dh1;
  if (!a.attn_mask.empty()) {
    dattn = arena.alloc_zero({T, C});
    dropout_backward(dattn, dh1, a.attn_mask);
  }
  TensorView datty = arena.alloc_zero({T, C});
  linear_backward(datty, s.grad(p.proj_w), s.grad(p.proj_b), dattn, a.atty, value(p.proj_w),
                  kConv1D);
  TensorView dqkv = arena.alloc_zero({T, 3 * C});
  causal_attention_backward(dqkv, datty, a.qkv, a.att, config_.n_head);
  TensorView dln1 = arena.alloc_zero({T, C});
  linear_backward(dln1, s.grad(p.attn_w), s.grad(p.attn_b), dqkv, a.ln1, value(p.attn_w), kConv1D);
  layernorm_backward(dx, s.grad(p.ln1_w), s.grad(p.ln1_b), dln1, a.x, value(p.ln1_w), a.ln1_mean,
                     a.ln1_rstd);
  return dx;
}

// ---- final LayerNorm ---------------------------------------------------------------------

TensorView Gpt2::final_ln(Gpt2Pass& pass, TensorView x, Arena& arena) const {
  const int64_t T = pass.T, C = config_.n_embd;
  check_shape("gpt2 final_ln", "x", x, {T, C});
  pass.lnf_in = x;
  pass.lnf = arena.alloc({T, C});
  pass.lnf_mean = arena.alloc({T});
  pass.lnf_rstd = arena.alloc({T});
  layernorm_forward(pass.lnf, pass.lnf_mean, pass.lnf_rstd, x, value(ids_->lnf_w),
                    value(ids_->lnf_b), config_.layer_norm_epsilon);
  return pass.lnf;
}

TensorView Gpt2::final_ln_backward(Gpt2Pass& pass, TensorView dout, Arena& arena) {
  if (pass.lnf.empty()) throw std::invalid_argument("gpt2: final_ln_backward without final_ln");
  check_shape("gpt2 final_ln_backward", "dout", dout, {pass.T, config_.n_embd});
  TensorView dx = arena.alloc_zero({pass.T, config_.n_embd});
  layernorm_backward(dx, store_->grad(ids_->lnf_w), store_->grad(ids_->lnf_b), dout, pass.lnf_in,
                     value(ids_->lnf_w), pass.lnf_mean, pass.lnf_rstd);
  return dx;
}

// ---- whole model -------------------------------------------------------------------------

TensorView Gpt2::forward(Gpt2Pass& pass, std::span<const int32_t> ids, Arena& arena) const {
  TensorView h = embed(pass, ids, arena);
  for (int i = 0; i < config_.n_layer; ++i) h = block(i, pass, h, arena);
  return final_ln(pass, h, arena);
}

void Gpt2::backward(Gpt2Pass& pass, TensorView dhidden, Arena& arena) {
  TensorView d = final_ln_backward(pass, dhidden, arena);
  for (int i = config_.n_layer - 1; i >= 0; --i) d = block_backward(i, pass, d, arena);
  embed_backward(pass, d, arena);
}

void Gpt2::logits(TensorView out, TensorView hidden) const {
  linear_forward(out, hidden, value(ids_->wte), {}, WeightLayout::kOutIn);
}

// dhidden += dlogits wte; dwte += dlogits^T hidden (skipped when wte is frozen).
void Gpt2::logits_backward(TensorView dhidden, TensorView dlogits, TensorView hidden) {
  linear_backward(dhidden, store_->grad(ids_->wte), {}, dlogits, hidden, value(ids_->wte),
                  WeightLayout::kOutIn);
}

// ---- key/value cache -----------------------------------------------------------------------

Gpt2KvCache Gpt2::make_kv_cache(int64_t capacity) const {
  if (capacity <= 0 || capacity > config_.n_positions)
    throw std::invalid_argument("gpt2: kv cache capacity " + std::to_string(capacity) +
                                " outside [1, n_positions=" + std::to_string(config_.n_positions) +
                                "]");
  Gpt2KvCache cache;
  cache.capacity = capacity;
  cache.kv.resize(static_cast<size_t>(config_.n_layer));  // rows are added as tokens arrive
  return cache;
}

TensorView Gpt2::block_cached(int i, Gpt2KvCache& cache, TensorView x, Arena& arena) const {
  if (i < 0 || i >= config_.n_layer)
    throw std::invalid_argument("gpt2: block index " + std::to_string(i) + " outside [0, " +
                                std::to_string(config_.n_layer) + ")");
  if (static_cast<int>(cache.kv.size()) != config_.n_layer)
    throw std::invalid_argument("gpt2: kv cache was not made by this model");
  const int64_t C = config_.n_embd, I = config_.inner();
  check_arg(x.ndim == 2 && x.dim(1) == C, "gpt2 block_cached",
            "x must be [Tn," + std::to_string(C) + "], got " + x.str());
  const int64_t Tn = x.dim(0), past = cache.length, Tk = past + Tn;
  if (Tk > cache.capacity)
    throw std::invalid_argument("gpt2: kv cache holds " + std::to_string(cache.capacity) +
                                " tokens; " + std::to_string(past) + " + " + std::to_string(Tn) +
                                " do not fit");
  const Ids::Block& p = ids_->blocks[i];
  const float eps = config_.layer_norm_epsilon;
  TensorView ln1 = arena.alloc({Tn, C}), mean = arena.alloc({Tn}), rstd = arena.alloc({Tn});
  layernorm_forward(ln1, mean, rstd, x, value(p.ln1_w), value(p.ln1_b), eps);
  TensorView qkv = arena.alloc({Tn, 3 * C});
  linear_forward(qkv, ln1, value(p.attn_w), value(p.attn_b), kConv1D);
  // Queries to their own buffer; keys and values appended to the cache (k | v per row).
  TensorView q = arena.alloc({Tn, C});
  cache.kv[i].reserve(static_cast<size_t>(Tk * 2 * C), static_cast<size_t>(past * 2 * C));
  float* kv = cache.kv[i].data();
  for (int64_t t = 0; t < Tn; ++t) {
    std::memcpy(q.data + t * C, qkv.data + t * 3 * C, C * sizeof(float));
    std::memcpy(kv + (past + t) * 2 * C, qkv.data + t * 3 * C + C, 2 * C * sizeof(float));
  }
  cache.key_begin.assign(static_cast<size_t>(Tn), 0);
  cache.key_end.resize(static_cast<size_t>(Tn));
  for (int64_t t = 0; t < Tn; ++t) cache.key_end[t] = static_cast<int32_t>(past + t + 1);
  TensorView att = arena.alloc({config_.n_head, Tn, Tk});
  TensorView atty = arena.alloc({Tn, C});
  cross_attention_forward(atty, att, q, TensorView(kv, {Tk, 2 * C}), config_.n_head,
                          cache.key_begin, cache.key_end);
  TensorView h1 = arena.alloc({Tn, C});
  linear_forward(h1, atty, value(p.proj_w), value(p.proj_b), kConv1D);
  residual_forward(h1, h1, x);
  TensorView ln2 = arena.alloc({Tn, C});
  layernorm_forward(ln2, mean, rstd, h1, value(p.ln2_w), value(p.ln2_b), eps);
  TensorView fc = arena.alloc({Tn, I});
  linear_forward(fc, ln2, value(p.fc_w), value(p.fc_b), kConv1D);
  gelu_forward(fc, fc, GeluKind::kTanh);
  TensorView out = arena.alloc({Tn, C});
  linear_forward(out, fc, value(p.mproj_w), value(p.mproj_b), kConv1D);
  residual_forward(out, out, h1);
  return out;
}

TensorView Gpt2::embed_cached(const Gpt2KvCache& cache, std::span<const int32_t> ids,
                              Arena& arena) const {
  if (ids.empty()) throw std::invalid_argument("gpt2: empty token sequence");
  TensorView h = arena.alloc({static_cast<int64_t>(ids.size()), config_.n_embd});
  embed_into(h, ids, cache.length);
  return h;
}

TensorView Gpt2::final_ln_inference(TensorView x, Arena& arena) const {
  const int64_t C = config_.n_embd;
  check_arg(x.ndim == 2 && x.dim(1) == C, "gpt2 final_ln_inference",
            "x must be [T," + std::to_string(C) + "], got " + x.str());
  const int64_t T = x.dim(0);
  TensorView out = arena.alloc({T, C}), mean = arena.alloc({T}), rstd = arena.alloc({T});
  layernorm_forward(out, mean, rstd, x, value(ids_->lnf_w), value(ids_->lnf_b),
                    config_.layer_norm_epsilon);
  return out;
}

TensorView Gpt2::forward_cached(Gpt2KvCache& cache, std::span<const int32_t> ids,
                                Arena& arena) const {
  TensorView h = embed_cached(cache, ids, arena);
  for (int i = 0; i < config_.n_layer; ++i) h = block_cached(i, cache, h, arena);
  commit(cache, static_cast<int64_t>(ids.size()));
  return final_ln_inference(h, arena);
}

}  // namespace vlmhrl::model
