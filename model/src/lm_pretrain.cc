#include "vlmhrl/model/lm_pretrain.h"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <numbers>
#include <stdexcept>
#include <string>

#include "vlmhrl/base/atomic_file.h"
#include "vlmhrl/model/ops/cross_entropy.h"
#include "vlmhrl/model/rng.h"
#include "vlmhrl/model/safetensors.h"

namespace vlmhrl::model {

namespace fs = std::filesystem;

double lm_sequence_loss(Gpt2& model, std::span<const int32_t> tokens, Arena& arena, bool backward,
                        float scale, bool train, uint64_t dropout_seed) {
  if (tokens.size() < 2) throw std::invalid_argument("lm_sequence_loss: needs 2 or more tokens");
  const int64_t T = static_cast<int64_t>(tokens.size()) - 1, V = model.config().vocab_size;
  Gpt2Pass pass;
  pass.train = train;
  pass.dropout_seed = dropout_seed;
  const TensorView hidden = model.forward(pass, tokens.first(static_cast<size_t>(T)), arena);
  TensorView logits = arena.alloc({T, V});  // then probabilities, then their gradient
  TensorView losses = arena.alloc({T});
  model.logits(logits, hidden);
  const auto targets = tokens.subspan(1);
  const double loss = cross_entropy_forward(losses, logits, logits, targets);
  if (backward) {
    cross_entropy_backward(logits, logits, targets, scale);
    TensorView dhidden = arena.alloc_zero({T, model.config().n_embd});
    model.logits_backward(dhidden, logits, hidden);
    model.backward(pass, dhidden, arena);
  }
  return loss;
}

namespace {

constexpr const char* kLogHeader =
    "step,tokens,train_loss,held_out_loss,held_out_perplexity,lr,tokens_per_s";

// Window start of sequence b of step s: a pure function of the seed, so a resumed run draws
// the same windows as an uninterrupted one.
int64_t window_start(uint64_t seed, int64_t step, int b, int64_t range) {
  uint64_t st =
      seed * 0x9E3779B97F4A7C15ull + static_cast<uint64_t>(step) * 1024 + static_cast<uint64_t>(b);
  return static_cast<int64_t>(splitmix64(st) % static_cast<uint64_t>(range));
}

const std::string& meta(const std::map<std::string, std::string>& m, const std::string& k,
                        const fs::path& f) {
  const auto it = m.find(k);
  if (it == m.end()) throw std::runtime_error(f.string() + ": no \"" + k + "\" in __metadata__");
  return it->second;
}

}  // namespace

LmPretrainer::LmPretrainer(LmPretrainConfig config, std::vector<int32_t> tokens)
    : config_(std::move(config)), tokens_(std::move(tokens)) {
  const int64_t n = static_cast<int64_t>(tokens_.size());
  train_end_ = static_cast<int64_t>(std::floor(n * (1.0 - config_.held_out_fraction)));
  const int64_t window = config_.seq_len + 1;
  if (train_end_ < 2 * window || n - train_end_ < window)
    throw std::invalid_argument("lm pretrain: " + std::to_string(n) + " tokens are too few for " +
                                std::to_string(config_.seq_len) + "-token sequences and a " +
                                "held-out part");
  if (config_.seq_len > config_.lm.n_positions)
    throw std::invalid_argument("lm pretrain: seq_len exceeds the model's n_positions");
  if (config_.eval_every < 1 || config_.batch < 1 || config_.steps < 1)
    throw std::invalid_argument("lm pretrain: eval_every, batch and steps must be positive");
  for (int32_t t : tokens_)
    if (t < 0 || t >= config_.lm.vocab_size)
      throw std::invalid_argument("lm pretrain: token " + std::to_string(t) +
                                  " outside the vocabulary");
  model_ = std::make_unique<Gpt2>(config_.lm);
  Rng rng(config_.seed);
  model_->init_random(rng);
  AdamConfig ac;
  ac.lr = config_.lr;
  ac.beta2 = 0.95f;  // GPT-2/3 practice for LM pretraining
  ac.eps = 1e-8f;
  ac.weight_decay = config_.weight_decay;
  ac.decoupled_weight_decay = true;
  adam_ = std::make_unique<Adam>(model_->params(), ac);
}

LmPretrainer::~LmPretrainer() = default;

float LmPretrainer::lr_at(int64_t step) const {
  if (step < config_.warmup_steps)
    return config_.lr * static_cast<float>(step + 1) / static_cast<float>(config_.warmup_steps);
  const double span = std::max<int64_t>(1, config_.steps - config_.warmup_steps);
  const double t = std::min(1.0, static_cast<double>(step - config_.warmup_steps) / span);
  const double cosine = 0.5 * (1.0 + std::cos(std::numbers::pi * t));
  return static_cast<float>(config_.lr *
                            (config_.min_lr_ratio + (1.0 - config_.min_lr_ratio) * cosine));
}

double LmPretrainer::held_out_loss() {
  const int64_t window = config_.seq_len + 1;
  const int64_t n = static_cast<int64_t>(tokens_.size()) - train_end_;
  const int64_t windows = std::min<int64_t>(config_.eval_sequences, n / window);
  const int64_t stride = n / windows;
  double sum = 0.0;
  for (int64_t w = 0; w < windows; ++w) {
    arena_.reset();
    const auto seq = std::span<const int32_t>(tokens_).subspan(
        static_cast<size_t>(train_end_ + w * stride), static_cast<size_t>(window));
    sum += lm_sequence_loss(*model_, seq, arena_, false);
  }
  return sum / static_cast<double>(windows);
}

double LmPretrainer::step() {
  const int64_t window = config_.seq_len + 1;
  const int64_t range = train_end_ - window + 1;
  ParamStore& p = model_->params();
  p.zero_grad();
  const float scale = 1.0f / static_cast<float>(config_.batch * config_.seq_len);
  double loss = 0.0;
  for (int b = 0; b < config_.batch; ++b) {
    arena_.reset();
    const int64_t s0 = window_start(config_.seed, step_, b, range);
    const auto seq = std::span<const int32_t>(tokens_).subspan(static_cast<size_t>(s0),
                                                               static_cast<size_t>(window));
    const bool dropout = config_.lm.embd_pdrop > 0 || config_.lm.resid_pdrop > 0;
    loss += lm_sequence_loss(*model_, seq, arena_, true, scale, dropout,
                             config_.seed ^ (static_cast<uint64_t>(step_) << 8 | b));
  }
  clip_grad_norm(p, config_.max_grad_norm);
  adam_->config().lr = lr_at(step_);
  adam_->step();
  ++step_;
  return loss / config_.batch;
}

void LmPretrainer::save() {
  if (config_.out_dir.empty()) return;
  fs::create_directories(config_.out_dir);
  save_gpt2(config_.out_dir / "model.safetensors", *model_);
  SafetensorsWriter w;
  w.set_metadata("format", "vlmhrl-lm-pretrain");
  w.set_metadata("step", std::to_string(step_));
  w.set_metadata("adam_steps", std::to_string(adam_->steps()));
  const size_t n = model_->params().size();
  w.add_f32("adam.m", {static_cast<int64_t>(n)}, std::span<const float>(adam_->m(), n));
  w.add_f32("adam.v", {static_cast<int64_t>(n)}, std::span<const float>(adam_->v(), n));
  // The weights again: resume reads weights and Adam state from this one file, so a stop
  // between the two writes never pairs new weights with old moments.
  w.add_f32("params", {static_cast<int64_t>(n)},
            std::span<const float>(model_->params().data(), n));
  w.write(config_.out_dir / "train.safetensors");
}

bool LmPretrainer::resume() {
  if (config_.out_dir.empty()) return false;
  const fs::path tp = config_.out_dir / "train.safetensors";
  if (!fs::exists(tp)) return false;
  const SafetensorsFile f = SafetensorsFile::open(tp);
  if (meta(f.metadata(), "format", tp) != "vlmhrl-lm-pretrain")
    throw std::runtime_error(tp.string() + ": not a vlmhrl-lm-pretrain file");
  const size_t n = model_->params().size();
  const TensorEntry& em = f.at("adam.m");
  const TensorEntry& ev = f.at("adam.v");
  if (em.numel() != static_cast<int64_t>(n) || ev.numel() != static_cast<int64_t>(n))
    throw std::runtime_error(tp.string() + ": Adam state does not match the model");
  f.read_f32(em, std::span<float>(adam_->m(), n));
  f.read_f32(ev, std::span<float>(adam_->v(), n));
  if (const TensorEntry* ep = f.find("params")) {
    if (ep->numel() != static_cast<int64_t>(n))
      throw std::runtime_error(tp.string() + ": weights do not match the model");
    f.read_f32(*ep, std::span<float>(model_->params().data(), n));
  } else {  // written before the weights were kept here
    load_gpt2_weights(SafetensorsFile::open(config_.out_dir / "model.safetensors"), *model_);
  }
  adam_->set_steps(std::stoll(meta(f.metadata(), "adam_steps", tp)));
  step_ = std::stoll(meta(f.metadata(), "step", tp));
  return true;
}

void LmPretrainer::run(const std::atomic<bool>* cancel, bool print) {
  const bool files = !config_.out_dir.empty();
  const fs::path log_path = config_.out_dir / "log.csv";
  const int64_t tokens_per_step = static_cast<int64_t>(config_.batch) * config_.seq_len;
  if (files) {
    fs::create_directories(config_.out_dir);
    // Keep the rows the checkpoint covers, as the HRL trainer does.
    std::string kept = std::string(kLogHeader) + "\n";
    if (std::ifstream in(log_path); in) {
      std::string line;
      std::getline(in, line);
      while (std::getline(in, line))
        if (!line.empty() && std::stoll(line.substr(0, line.find(','))) <= step_)
          kept += line + "\n";
    }
    base::write_file_atomically(log_path, kept);
  }
  auto log_row = [&](double train_loss, double tps) {
    const double ho = held_out_loss();
    char row[256];
    std::snprintf(row, sizeof(row), "%lld,%lld,%.5f,%.5f,%.3f,%.6g,%.1f\n",
                  static_cast<long long>(step_), static_cast<long long>(step_ * tokens_per_step),
                  train_loss, ho, std::exp(ho), lr_at(std::max<int64_t>(0, step_ - 1)), tps);
    if (files) std::ofstream(log_path, std::ios::app) << row;
    if (print)
      std::fprintf(stderr,
                   "[lm] step %lld/%lld tokens %lld | train %.4f | held-out %.4f (perplexity "
                   "%.1f) | %.0f tokens/s\n",
                   static_cast<long long>(step_), static_cast<long long>(config_.steps),
                   static_cast<long long>(step_ * tokens_per_step), train_loss, ho, std::exp(ho),
                   tps);
  };
  if (step_ == 0) log_row(0.0, 0.0);
  auto last_ckpt = std::chrono::steady_clock::now();
  auto window_t0 = std::chrono::steady_clock::now();
  int64_t window_steps = 0;
  double window_loss = 0.0;
  while (step_ < config_.steps && !(cancel && cancel->load())) {
    window_loss += step();
    ++window_steps;
    if (step_ % config_.eval_every == 0 || step_ == config_.steps) {
      const double secs =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - window_t0).count();
      log_row(window_loss / window_steps, window_steps * tokens_per_step / std::max(secs, 1e-9));
      window_loss = 0.0;
      window_steps = 0;
      window_t0 = std::chrono::steady_clock::now();
    }
    if (std::chrono::duration<double>(std::chrono::steady_clock::now() - last_ckpt).count() >=
        config_.checkpoint_seconds) {
      save();
      last_ckpt = std::chrono::steady_clock::now();
    }
  }
  save();
}

}  // namespace vlmhrl::model
