// BatchNorm2d over [N,C,S] (S = H*W), train and eval (docs/design/backward.md §5.10).
#include "vlmhrl/model/ops/batchnorm.h"

#include <cmath>

#include "vlmhrl/model/threads.h"

namespace vlmhrl::model {

namespace {

struct BnDims {
  int64_t N, C, S;
};

BnDims check_bn(const char* op, TensorView x, TensorView y, TensorView weight, TensorView bias) {
  check_present(op, "inp", x);
  if (!(x.ndim >= 3)) fail_arg(op, "inp must be [N,C,H,W] or [N,C,S], got " + x.str());
  check_same_shape(op, "out/dout", y, "inp", x);
  const int64_t N = x.shape[0], C = x.shape[1];
  if (!weight.empty()) check_numel(op, "weight", weight, C);
  if (!bias.empty()) check_numel(op, "bias/dbias", bias, C);
  return {N, C, x.numel() / (N * C)};
}

// Accumulates dweight/dbias and, through dx_of, dinp, for one channel.
// Channels are independent: the loops split channels across threads.
}  // namespace

void batchnorm2d_forward_train(TensorView out, TensorView mean, TensorView rstd,
                               TensorView running_mean, TensorView running_var, TensorView inp,
                               TensorView weight, TensorView bias, float momentum, float eps) {
  const char* op = "batchnorm2d_forward_train";
  const auto d = check_bn(op, inp, out, weight, bias);
  check_numel(op, "mean", mean, d.C);
  check_numel(op, "rstd", rstd, d.C);
  const bool running = !running_mean.empty() || !running_var.empty();
  if (running) {
    check_numel(op, "running_mean", running_mean, d.C);
    check_numel(op, "running_var", running_var, d.C);
  }
  const int64_t m = d.N * d.S;
  if (!(m > 1 || !running)) fail_arg(op, "needs more than one value per channel, got " + inp.str());
  parallel_for(d.C, 1, [&](int64_t c0, int64_t c1) {
    for (int64_t c = c0; c < c1; ++c) {
      double sum = 0.0;
      for (int64_t n = 0; n < d.N; ++n) {
        const float* x = inp.data + (n * d.C + c) * d.S;
        for (int64_t s = 0; s < d.S; ++s) sum += x[s];
      }
      const double mu = sum / static_cast<double>(m);
      double sq = 0.0;
      for (int64_t n = 0; n < d.N; ++n) {
        const float* x = inp.data + (n * d.C + c) * d.S;
        for (int64_t s = 0; s < d.S; ++s) sq += (x[s] - mu) * (x[s] - mu);
      }
      const double var = sq / static_cast<double>(m);
      const float r = static_cast<float>(1.0 / std::sqrt(var + eps));
      const float muf = static_cast<float>(mu);
      const float g = weight.empty() ? 1.0f : weight.data[c];
      const float b = bias.empty() ? 0.0f : bias.data[c];
      for (int64_t n = 0; n < d.N; ++n) {
        const float* x = inp.data + (n * d.C + c) * d.S;
        float* y = out.data + (n * d.C + c) * d.S;
        for (int64_t s = 0; s < d.S; ++s) y[s] = (x[s] - muf) * r * g + b;
      }
      mean.data[c] = muf;
      rstd.data[c] = r;
      if (running) {
        const double unbiased = var * static_cast<double>(m) / static_cast<double>(m - 1);
        running_mean.data[c] =
            static_cast<float>((1.0 - momentum) * running_mean.data[c] + momentum * mu);
        running_var.data[c] =
            static_cast<float>((1.0 - momentum) * running_var.data[c] + momentum * unbiased);
      }
    }
  });
}

// dinp += (g r / m) (m dy - sum dy - xhat sum(dy xhat)).
void batchnorm2d_backward_train(TensorView dinp, TensorView dweight, TensorView dbias,
                                TensorView dout, TensorView inp, TensorView weight, TensorView mean,
                                TensorView rstd) {
  const char* op = "batchnorm2d_backward_train";
  const auto d = check_bn(op, inp, dout, weight, dbias);
  check_numel(op, "mean", mean, d.C);
  check_numel(op, "rstd", rstd, d.C);
  if (!dweight.empty()) check_numel(op, "dweight", dweight, d.C);
  if (!dinp.empty()) check_same_shape(op, "dinp", dinp, "inp", inp);
  const double m = static_cast<double>(d.N * d.S);
  parallel_for(d.C, 1, [&](int64_t c0, int64_t c1) {
    for (int64_t c = c0; c < c1; ++c) {
      const float mu = mean.data[c], r = rstd.data[c];
      double sg = 0.0, sgx = 0.0;
      for (int64_t n = 0; n < d.N; ++n) {
        const float* x = inp.data + (n * d.C + c) * d.S;
        const float* g = dout.data + (n * d.C + c) * d.S;
        for (int64_t s = 0; s < d.S; ++s) {
          sg += g[s];
          sgx += g[s] * ((x[s] - mu) * r);
        }
      }
      if (!dweight.empty()) dweight.data[c] += static_cast<float>(sgx);
      if (!dbias.empty()) dbias.data[c] += static_cast<float>(sg);
      if (dinp.empty()) continue;
      const float gamma = weight.empty() ? 1.0f : weight.data[c];
      const float k = static_cast<float>(gamma * r / m);
      const float msg = static_cast<float>(sg), msgx = static_cast<float>(sgx);
      const float mf = static_cast<float>(m);
      for (int64_t n = 0; n < d.N; ++n) {
        const float* x = inp.data + (n * d.C + c) * d.S;
        const float* g = dout.data + (n * d.C + c) * d.S;
        float* dx = dinp.data + (n * d.C + c) * d.S;
        for (int64_t s = 0; s < d.S; ++s) {
          dx[s] += k * (mf * g[s] - msg - (x[s] - mu) * r * msgx);
        }
      }
    }
  });
}

void batchnorm2d_forward_eval(TensorView out, TensorView inp, TensorView weight, TensorView bias,
                              TensorView running_mean, TensorView running_var, float eps) {
  const char* op = "batchnorm2d_forward_eval";
  const auto d = check_bn(op, inp, out, weight, bias);
  check_numel(op, "running_mean", running_mean, d.C);
  check_numel(op, "running_var", running_var, d.C);
  parallel_for(d.N * d.C, 16, [&](int64_t a, int64_t b) {
    for (int64_t nc = a; nc < b; ++nc) {
      const int64_t c = nc % d.C;
      const float r = 1.0f / std::sqrt(running_var.data[c] + eps);
      const float g = (weight.empty() ? 1.0f : weight.data[c]) * r;
      const float sh = (bias.empty() ? 0.0f : bias.data[c]) - running_mean.data[c] * g;
      const float* x = inp.data + nc * d.S;
      float* y = out.data + nc * d.S;
      for (int64_t s = 0; s < d.S; ++s) y[s] = x[s] * g + sh;
    }
  });
}

// dinp += dy g / sqrt(rv + eps); dweight += sum dy xhat (xhat from running stats).
void batchnorm2d_backward_eval(TensorView dinp, TensorView dweight, TensorView dbias,
                               TensorView dout, TensorView inp, TensorView weight,
                               TensorView running_mean, TensorView running_var, float eps) {
  const char* op = "batchnorm2d_backward_eval";
  const auto d = check_bn(op, inp, dout, weight, dbias);
  check_numel(op, "running_mean", running_mean, d.C);
  check_numel(op, "running_var", running_var, d.C);
  if (!dweight.empty()) check_numel(op, "dweight", dweight, d.C);
  if (!dinp.empty()) check_same_shape(op, "dinp", dinp, "inp", inp);
  parallel_for(d.C, 1, [&](int64_t c0, int64_t c1) {
    for (int64_t c = c0; c < c1; ++c) {
      const float r = 1.0f / std::sqrt(running_var.data[c] + eps);
      const float mu = running_mean.data[c];
      const float g = (weight.empty() ? 1.0f : weight.data[c]) * r;
      double sg = 0.0, sgx = 0.0;
      for (int64_t n = 0; n < d.N; ++n) {
        const float* x = inp.data + (n * d.C + c) * d.S;
        const float* dy = dout.data + (n * d.C + c) * d.S;
        for (int64_t s = 0; s < d.S; ++s) {
          sg += dy[s];
          sgx += dy[s] * (x[s] - mu) * r;
          if (!dinp.empty()) dinp.data[(n * d.C + c) * d.S + s] += dy[s] * g;
        }
      }
      if (!dweight.empty()) dweight.data[c] += static_cast<float>(sgx);
      if (!dbias.empty()) dbias.data[c] += static_cast<float>(sg);
    }
  });
}

}  // namespace vlmhrl::model
