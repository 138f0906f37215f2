// Vision encoder (docs/design/flamingo.md §3.6): BOW (symbolic) or patch (RGB) stem, then two
// Conv3x3 + BatchNorm2d + ReLU layers, then 49 tokens (and a Linear W -> d when W != d). The
// convolutions and both their gradients go through Winograd F(4x4, 3x3) or F(2x2, 3x3)
// (ops/winograd.h, network_winograd_tile).
#include <cstring>
#include <stdexcept>

#include "common.h"

namespace vlmhrl::model::flamingo {

namespace {
constexpr int64_t kGrid = 7, kCells = 49;
}  // namespace

void VisionEncoder::register_params(ParamStore& store, const std::string& prefix, int64_t d,
                                    const FlamingoVisionConfig& config) {
  s_ = &store;
  d_ = d;
  cfg_ = config;
  const int64_t W = config.width;
  if (config.input == VisionInput::kSymbolic) {
    bow_ = store.add(prefix + ".bow.weight", {3 * static_cast<int64_t>(config.bow_max_value), W});
  } else {
    const int64_t P = config.rgb_size / kGrid;
    patch_w_ = store.add(prefix + ".patch.weight", {W, P * P * 3});
    patch_b_ = store.add(prefix + ".patch.bias", {W});
  }
  for (int k = 0; k < 2; ++k) {
    const std::string p = prefix + ".conv" + std::to_string(k + 1);
    const std::string b = prefix + ".bn" + std::to_string(k + 1);
    layer_[k].conv_w = store.add(p + ".weight", {W, W, 3, 3});
    layer_[k].conv_b = store.add(p + ".bias", {W});
    layer_[k].bn_w = store.add(b + ".weight", {W});
    layer_[k].bn_b = store.add(b + ".bias", {W});
    run_mean_[k] = FloatBuffer(static_cast<size_t>(W));
    run_var_[k] = FloatBuffer(static_cast<size_t>(W));
  }
  if (W != d) proj_ = store.add(prefix + ".proj.weight", {d, W});
}

void VisionEncoder::init(Rng& rng) {
  const int64_t W = cfg_.width;
  if (bow_ >= 0) init_normal(s_->value(bow_), rng, 0.0f, 1.0f);
  if (patch_w_ >= 0) {
    const int64_t fan_in = s_->value(patch_w_).dim(1);
    init_fan_in_uniform(s_->value(patch_w_), rng, fan_in);
    init_fan_in_uniform(s_->value(patch_b_), rng, fan_in);
  }
  for (int k = 0; k < 2; ++k) {
    init_fan_in_uniform(s_->value(layer_[k].conv_w), rng, W * 9);
    init_fan_in_uniform(s_->value(layer_[k].conv_b), rng, W * 9);
    init_constant(s_->value(layer_[k].bn_w), 1.0f);
    init_constant(s_->value(layer_[k].bn_b), 0.0f);
    run_mean_[k].fill(0.0f);
    run_var_[k].fill(1.0f);
  }
  if (proj_ >= 0) detail::init_linear(*s_, proj_, rng);
}

std::shared_ptr<const VisionEncoder::ConvTransform> VisionEncoder::conv_transform(int k) const {
  const int64_t W = cfg_.width;
  const std::span<const float> w = s_->values(layer_[k].conv_w);
  std::lock_guard lock(transforms_->mu);
  std::shared_ptr<const ConvTransform>& t = transforms_->conv[k];
  if (t && std::memcmp(t->weight.data(), w.data(), w.size_bytes()) == 0) return t;
  auto fresh = std::make_shared<ConvTransform>();
  fresh->weight.assign(w.begin(), w.end());
  const TensorView weight(fresh->weight.data(), {W, W, 3, 3});
  // The tiles this width uses: one image's, and a batch's.
  for (const int64_t images : {1, 2}) {
    const WinogradTile tile = network_winograd_tile(images, W);
    std::vector<float>& u = fresh->u[static_cast<int>(tile)];
    if (!u.empty()) continue;
    u.resize(static_cast<size_t>(winograd_points(tile) * W * W));
    winograd_3x3_weight(TensorView(u.data(), {winograd_points(tile), W, W}), weight,
                        ConvLayout::kOIHW);
  }
  t = std::move(fresh);
  return t;
}

int64_t VisionEncoder::image_bytes() const {
  return cfg_.input == VisionInput::kSymbolic
             ? kCells * 3
             : static_cast<int64_t>(cfg_.rgb_size) * cfg_.rgb_size * 3;
}

void VisionEncoder::running_stats_sums(const Pass& p, std::span<double> sums) const {
  const int64_t W = cfg_.width;
  if (static_cast<int64_t>(sums.size()) != 2 * W)
    throw std::invalid_argument("flamingo vision: running_stats_sums needs 2W entries");
  if (p.N == 0) return;
  batchnorm_channel_sums(sums.first(W), p.c1);
  batchnorm_channel_sums(sums.subspan(W, W), p.c2);
}

void VisionEncoder::running_stats_sq_dev(const Pass& p, std::span<const double> mean,
                                         std::span<double> sq) const {
  const int64_t W = cfg_.width;
  if (static_cast<int64_t>(sq.size()) != 2 * W || static_cast<int64_t>(mean.size()) != 2 * W)
    throw std::invalid_argument("flamingo vision: running_stats_sq_dev needs 2W entries");
  if (p.N == 0) return;
  batchnorm_channel_sq_dev(sq.first(W), p.c1, mean.first(W));
  batchnorm_channel_sq_dev(sq.subspan(W, W), p.c2, mean.subspan(W, W));
}

void VisionEncoder::update_running_stats(std::span<const double> mean, std::span<const double> sq,
                                         int64_t rows) const {
  const auto W = static_cast<size_t>(cfg_.width);
  for (int k = 0; k < 2; ++k)
    batchnorm_update_running(running_mean(k), running_var(k), mean.subspan(k * W, W),
                             sq.subspan(k * W, W), rows, cfg_.bn_momentum);
}

TensorView VisionEncoder::forward(Pass& p, std::span<const uint8_t> images, int64_t N,
                                  bool batch_stats, bool update_running_stats, Arena& arena) const {
  const int64_t W = cfg_.width;
  if (N <= 0 || static_cast<int64_t>(images.size()) != N * image_bytes())
    throw std::invalid_argument("flamingo vision: " + std::to_string(images.size()) +
                                " bytes for " + std::to_string(N) + " images of " +
                                std::to_string(image_bytes()) + " bytes");
  p.N = N;
  p.batch_stats = batch_stats;
  p.stem = arena.alloc({N, kGrid, kGrid, W});
  if (cfg_.input == VisionInput::kSymbolic) {
    p.symbols.assign(images.begin(), images.end());
    bow_embedding_forward(p.stem, p.symbols, s_->value(bow_), cfg_.bow_max_value);
  } else {
    const int64_t S = cfg_.rgb_size, P = S / kGrid, K = P * P * 3;
    p.patches = arena.alloc({N * kCells, K});
    for (int64_t n = 0; n < N; ++n)
      for (int64_t pi = 0; pi < kGrid; ++pi)
        for (int64_t pj = 0; pj < kGrid; ++pj) {
          float* row = p.patches.data + (n * kCells + pi * kGrid + pj) * K;
          for (int64_t y = 0; y < P; ++y) {
            const uint8_t* src = images.data() + ((n * S + pi * P + y) * S + pj * P) * 3;
            for (int64_t x = 0; x < P * 3; ++x) row[y * P * 3 + x] = src[x] * (1.0f / 255.0f);
          }
        }
    linear_forward(TensorView(p.stem.data, {N * kCells, W}), p.patches, s_->value(patch_w_),
                   s_->value(patch_b_));
  }
  TensorView x = p.stem;
  TensorView* conv[2] = {&p.c1, &p.c2};
  TensorView* mean[2] = {&p.bn1_mean, &p.bn2_mean};
  TensorView* rstd[2] = {&p.bn1_rstd, &p.bn2_rstd};
  TensorView* relu[2] = {&p.r1, &p.r2};
  for (int k = 0; k < 2; ++k) {
    const ConvBn& l = layer_[k];
    *conv[k] = arena.alloc({N, kGrid, kGrid, W});
    const std::shared_ptr<const ConvTransform> t = conv_transform(k);
    const WinogradTile tile = network_winograd_tile(N, W);
    const TensorView u(const_cast<float*>(t->u[static_cast<int>(tile)].data()),
                       {winograd_points(tile), W, W});
    winograd_3x3_forward(*conv[k], x, u, s_->value(l.conv_b));
    *relu[k] = arena.alloc({N, kGrid, kGrid, W});
    *mean[k] = arena.alloc({W});
    *rstd[k] = arena.alloc({W});
    if (batch_stats) {
      batchnorm_forward_train(*relu[k], *mean[k], *rstd[k],
                              update_running_stats ? running_mean(k) : TensorView{},
                              update_running_stats ? running_var(k) : TensorView{}, *conv[k],
                              s_->value(l.bn_w), s_->value(l.bn_b), cfg_.bn_momentum, cfg_.bn_eps);
    } else {
      // Eval mode: keep the running statistics used here (mean / var) for the backward.
      detail::copy_into(*mean[k], running_mean(k));
      detail::copy_into(*rstd[k], running_var(k));
      batchnorm_forward_eval(*relu[k], *conv[k], s_->value(l.bn_w), s_->value(l.bn_b), *mean[k],
                             *rstd[k], cfg_.bn_eps);
      if (update_running_stats) {
        TensorView tmp = arena.alloc({N, kGrid, kGrid, W});
        TensorView m = arena.alloc({W}), r = arena.alloc({W});
        batchnorm_forward_train(tmp, m, r, running_mean(k), running_var(k), *conv[k],
                                s_->value(l.bn_w), s_->value(l.bn_b), cfg_.bn_momentum,
                                cfg_.bn_eps);
      }
    }
    relu_forward(*relu[k], *relu[k]);
    x = *relu[k];
  }
  const TensorView tokens(p.r2.data, {N, kCells, W});
  if (proj_ < 0) {
    p.out = tokens;
  } else {
    p.out = arena.alloc({N, kCells, d_});
    linear_forward(p.out, tokens, s_->value(proj_), {});
  }
  return p.out;
}

void VisionEncoder::backward(const Pass& p, TensorView dout, Arena& arena) const {
  const int64_t N = p.N, W = cfg_.width;
  check_shape("flamingo vision backward", "dout", dout, {N, kCells, d_});
  TensorView dx(dout.data, {N, kGrid, kGrid, W});
  if (proj_ >= 0) {
    dx = arena.alloc_zero({N, kGrid, kGrid, W});
    linear_backward(TensorView(dx.data, {N, kCells, W}), s_->grad(proj_), {}, dout,
                    TensorView(p.r2.data, {N, kCells, W}), s_->value(proj_));
  }
  const TensorView* input[2] = {&p.stem, &p.r1};
  const TensorView* conv[2] = {&p.c1, &p.c2};
  const TensorView* mean[2] = {&p.bn1_mean, &p.bn2_mean};
  const TensorView* rstd[2] = {&p.bn1_rstd, &p.bn2_rstd};
  const TensorView* relu[2] = {&p.r1, &p.r2};
  for (int k = 1; k >= 0; --k) {
    const ConvBn& l = layer_[k];
    TensorView dbn = arena.alloc_zero({N, kGrid, kGrid, W});
    relu_backward(dbn, dx, *relu[k]);
    TensorView dconv = arena.alloc_zero({N, kGrid, kGrid, W});
    if (p.batch_stats) {
      batchnorm_backward_train(dconv, s_->grad(l.bn_w), s_->grad(l.bn_b), dbn, *conv[k],
                               s_->value(l.bn_w), *mean[k], *rstd[k]);
    } else {
      batchnorm_backward_eval(dconv, s_->grad(l.bn_w), s_->grad(l.bn_b), dbn, *conv[k],
                              s_->value(l.bn_w), *mean[k], *rstd[k], cfg_.bn_eps);
    }
    TensorView dprev = arena.alloc_zero({N, kGrid, kGrid, W});
    const WinogradTile tile = network_winograd_tile(N, W);
    winograd_3x3_weight_grad(s_->grad(l.conv_w), s_->grad(l.conv_b), *input[k], dconv, tile);
    // Once per backward: not worth a cache.
    TensorView u = arena.alloc({winograd_points(tile), W, W});
    winograd_3x3_weight_input_grad(u, s_->value(l.conv_w), ConvLayout::kOIHW);
    winograd_3x3_forward(dprev, dconv, u, {}, /*accumulate=*/true);
    dx = dprev;
  }
  // dx is now d(stem) [N,7,7,W].
  if (cfg_.input == VisionInput::kSymbolic) {
    bow_embedding_backward(s_->grad(bow_), dx, p.symbols, cfg_.bow_max_value);
  } else {
    linear_backward({}, s_->grad(patch_w_), s_->grad(patch_b_),
                    TensorView(dx.data, {N * kCells, W}), p.patches, s_->value(patch_w_));
  }
}

}  // namespace vlmhrl::model::flamingo
