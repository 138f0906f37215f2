// BatchNorm over channel-last [M, C] rows, train and eval (docs/design/backward.md §5.10).
// Statistics run row by row (each row a contiguous vector of C channels); applying the affine
// map splits the rows across threads.
#include "vlmhrl/model/ops/batchnorm.h"

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "vlmhrl/model/threads.h"

namespace vlmhrl::model {

namespace {

struct BnDims {
  int64_t M, C;
};

BnDims check_bn(const char* op, TensorView x, TensorView y, TensorView weight, TensorView bias) {
  check_present(op, "inp", x);
  check_same_shape(op, "out/dout", y, "inp", x);
  const int64_t C = x.cols();
  if (!weight.empty()) check_numel(op, "weight", weight, C);
  if (!bias.empty()) check_numel(op, "bias/dbias", bias, C);
  return {x.rows(), C};
}

// out[r, c] = inp[r, c] scale[c] + shift[c].
void apply_affine(TensorView out, TensorView inp, const float* scale, const float* shift,
                  BnDims d) {
  parallel_for(d.M, 256, [&](int64_t r0, int64_t r1) {
    for (int64_t r = r0; r < r1; ++r) {
      const float* x = inp.data + r * d.C;
      float* o = out.data + r * d.C;
      for (int64_t c = 0; c < d.C; ++c) o[c] = x[c] * scale[c] + shift[c];
    }
  });
}

// dweight += sum(dy xhat), dbias += sum(dy); then, when dinp is given,
// dinp += a (dy - mdy - xhat mdyx) with a = weight rstd and the means mdy, mdyx of dy and
// dy xhat in train mode (0 in eval mode, where the statistics are constants).
void backward_rows(TensorView dinp, TensorView dweight, TensorView dbias, TensorView dout,
                   TensorView inp, TensorView weight, const float* mean, const float* rstd,
                   bool batch_stats, BnDims d, const CrossProcessSum* across = nullptr) {
  std::vector<double> sdy(static_cast<size_t>(d.C), 0.0), sdyx(static_cast<size_t>(d.C), 0.0);
  for (int64_t r = 0; r < d.M; ++r) {
    const float* x = inp.data + r * d.C;
    const float* g = dout.data + r * d.C;
    for (int64_t c = 0; c < d.C; ++c) {
      sdy[c] += g[c];
      sdyx[c] += g[c] * (x[c] - mean[c]) * rstd[c];
    }
  }
  for (int64_t c = 0; c < d.C; ++c) {
    if (!dweight.empty()) dweight.data[c] += static_cast<float>(sdyx[c]);
    if (!dbias.empty()) dbias.data[c] += static_cast<float>(sdy[c]);
  }
  // Shared over processes: the means over every process's rows (the parameter gradients
  // above keep this process's part; the processes add those with the other gradients).
  double m = static_cast<double>(d.M);
  if (batch_stats && across != nullptr) {
    std::vector<double> s(2 * static_cast<size_t>(d.C) + 1);
    std::copy(sdy.begin(), sdy.end(), s.begin());
    std::copy(sdyx.begin(), sdyx.end(), s.begin() + d.C);
    s.back() = m;
    (*across)(s);
    std::copy(s.begin(), s.begin() + d.C, sdy.begin());
    std::copy(s.begin() + d.C, s.begin() + 2 * d.C, sdyx.begin());
    m = s.back();
  }
  if (dinp.empty()) return;
  std::vector<float> a(static_cast<size_t>(d.C)), mdy(a.size()), mdyx(a.size());
  for (int64_t c = 0; c < d.C; ++c) {
    a[c] = (weight.empty() ? 1.0f : weight.data[c]) * rstd[c];
    mdy[c] = batch_stats ? static_cast<float>(sdy[c] / m) : 0.0f;
    mdyx[c] = batch_stats ? static_cast<float>(sdyx[c] / m) : 0.0f;
  }
  parallel_for(d.M, 256, [&](int64_t r0, int64_t r1) {
    for (int64_t r = r0; r < r1; ++r) {
      const float* x = inp.data + r * d.C;
      const float* g = dout.data + r * d.C;
      float* dx = dinp.data + r * d.C;
      for (int64_t c = 0; c < d.C; ++c) {
        const float xhat = (x[c] - mean[c]) * rstd[c];
        dx[c] += a[c] * (g[c] - mdy[c] - xhat * mdyx[c]);
      }
    }
  });
}

}  // namespace

void batchnorm_forward_train(TensorView out, TensorView mean, TensorView rstd,
                             TensorView running_mean, TensorView running_var, TensorView inp,
                             TensorView weight, TensorView bias, float momentum, float eps,
                             const CrossProcessSum* across) {
  const char* op = "batchnorm_forward_train";
  const auto d = check_bn(op, inp, out, weight, bias);
  check_numel(op, "mean", mean, d.C);
  check_numel(op, "rstd", rstd, d.C);
  const bool running = !running_mean.empty() || !running_var.empty();
  if (running) {
    check_numel(op, "running_mean", running_mean, d.C);
    check_numel(op, "running_var", running_var, d.C);
  }
  const size_t C = static_cast<size_t>(d.C);
  // [C] channel sums, then the row count; with `across` both over every process.
  std::vector<double> sum(C + 1, 0.0), sq(C, 0.0), mu(C);
  batchnorm_channel_sums(std::span<double>(sum).first(C), inp);
  sum[C] = static_cast<double>(d.M);
  if (across != nullptr) (*across)(sum);
  const auto M = static_cast<int64_t>(sum[C]);
  if (!(M > 1 || !running))
    fail_arg(op, "needs more than one value per channel, got " + inp.str() +
                     (across != nullptr ? " (" + std::to_string(M) + " over the processes)" : ""));
  for (size_t c = 0; c < C; ++c) mu[c] = sum[c] / static_cast<double>(M);
  batchnorm_channel_sq_dev(sq, inp, mu);
  if (across != nullptr) (*across)(sq);
  std::vector<float> scale(C), shift(C);
  for (size_t c = 0; c < C; ++c) {
    const double var = sq[c] / static_cast<double>(M);
    const float r = static_cast<float>(1.0 / std::sqrt(var + eps));
    const float muf = static_cast<float>(mu[c]);
    mean.data[c] = muf;
    rstd.data[c] = r;
    scale[c] = (weight.empty() ? 1.0f : weight.data[c]) * r;
    shift[c] = (bias.empty() ? 0.0f : bias.data[c]) - muf * scale[c];
  }
  if (running) batchnorm_update_running(running_mean, running_var, mu, sq, M, momentum);
  apply_affine(out, inp, scale.data(), shift.data(), d);
}

void batchnorm_channel_sums(std::span<double> sum, TensorView inp) {
  const int64_t C = inp.cols(), M = inp.rows();
  if (static_cast<int64_t>(sum.size()) != C)
    fail_arg("batchnorm_channel_sums", "sum has " + std::to_string(sum.size()) + " entries for " +
                                           std::to_string(C) + " channels");
  for (int64_t r = 0; r < M; ++r) {
    const float* x = inp.data + r * C;
    for (int64_t c = 0; c < C; ++c) sum[c] += x[c];
  }
}

void batchnorm_channel_sq_dev(std::span<double> sq, TensorView inp, std::span<const double> mean) {
  const int64_t C = inp.cols(), M = inp.rows();
  if (static_cast<int64_t>(sq.size()) != C || static_cast<int64_t>(mean.size()) != C)
    fail_arg("batchnorm_channel_sq_dev", "sq / mean have " + std::to_string(sq.size()) + " / " +
                                             std::to_string(mean.size()) + " entries for " +
                                             std::to_string(C) + " channels");
  for (int64_t r = 0; r < M; ++r) {
    const float* x = inp.data + r * C;
    for (int64_t c = 0; c < C; ++c) {
      const double dv = x[c] - mean[c];
      sq[c] += dv * dv;
    }
  }
}

void batchnorm_update_running(TensorView running_mean, TensorView running_var,
                              std::span<const double> mean, std::span<const double> sq, int64_t m,
                              float momentum) {
  const char* op = "batchnorm_update_running";
  const auto C = static_cast<int64_t>(mean.size());
  check_numel(op, "running_mean", running_mean, C);
  check_numel(op, "running_var", running_var, C);
  if (static_cast<int64_t>(sq.size()) != C)
    fail_arg(op, "sq has " + std::to_string(sq.size()) + " entries for " + std::to_string(C) +
                     " channels");
  if (m < 2) fail_arg(op, "needs more than one value per channel, got " + std::to_string(m));
  for (int64_t c = 0; c < C; ++c) {
    const double var = sq[c] / static_cast<double>(m);
    const double unbiased = var * static_cast<double>(m) / static_cast<double>(m - 1);
    const auto muf = static_cast<float>(mean[c]);
    running_mean.data[c] = (1.0f - momentum) * running_mean.data[c] + momentum * muf;
    running_var.data[c] =
        (1.0f - momentum) * running_var.data[c] + momentum * static_cast<float>(unbiased);
  }
}

void batchnorm_backward_train(TensorView dinp, TensorView dweight, TensorView dbias,
                              TensorView dout, TensorView inp, TensorView weight, TensorView mean,
                              TensorView rstd, const CrossProcessSum* across) {
  const char* op = "batchnorm_backward_train";
  const auto d = check_bn(op, inp, dout, weight, dbias);
  check_numel(op, "mean", mean, d.C);
  check_numel(op, "rstd", rstd, d.C);
  if (!dweight.empty()) check_numel(op, "dweight", dweight, d.C);
  if (!dinp.empty()) check_same_shape(op, "dinp", dinp, "inp", inp);
  backward_rows(dinp, dweight, dbias, dout, inp, weight, mean.data, rstd.data, true, d, across);
}

void batchnorm_forward_eval(TensorView out, TensorView inp, TensorView weight, TensorView bias,
                            TensorView running_mean, TensorView running_var, float eps) {
  const char* op = "batchnorm_forward_eval";
  const auto d = check_bn(op, inp, out, weight, bias);
  check_numel(op, "running_mean", running_mean, d.C);
  check_numel(op, "running_var", running_var, d.C);
  std::vector<float> scale(static_cast<size_t>(d.C)), shift(scale.size());
  for (int64_t c = 0; c < d.C; ++c) {
    const float r = 1.0f / std::sqrt(running_var.data[c] + eps);
    scale[c] = (weight.empty() ? 1.0f : weight.data[c]) * r;
    shift[c] = (bias.empty() ? 0.0f : bias.data[c]) - running_mean.data[c] * scale[c];
  }
  apply_affine(out, inp, scale.data(), shift.data(), d);
}

void batchnorm_backward_eval(TensorView dinp, TensorView dweight, TensorView dbias, TensorView dout,
                             TensorView inp, TensorView weight, TensorView running_mean,
                             TensorView running_var, float eps) {
  const char* op = "batchnorm_backward_eval";
  const auto d = check_bn(op, inp, dout, weight, dbias);
  check_numel(op, "running_mean", running_mean, d.C);
  check_numel(op, "running_var", running_var, d.C);
  if (!dweight.empty()) check_numel(op, "dweight", dweight, d.C);
  if (!dinp.empty()) check_same_shape(op, "dinp", dinp, "inp", inp);
  std::vector<float> rstd(static_cast<size_t>(d.C));
  for (int64_t c = 0; c < d.C; ++c) rstd[c] = 1.0f / std::sqrt(running_var.data[c] + eps);
  backward_rows(dinp, dweight, dbias, dout, inp, weight, running_mean.data, rstd.data(), false, d);
}

}  // namespace vlmhrl::model
