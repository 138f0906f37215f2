// A plain double-precision GPT-2 forward written directly from docs/design/gpt2.md §4.2,
// independent of the engine: the reference the GPT-2 tests compare against.
#pragma once

#include <cmath>
#include <map>
#include <string>
#include <vector>

namespace vlmhrl::model::testing {

struct ReferenceGpt2 {
  int n_layer, n_embd, n_head, n_inner;
  double eps = 1e-5;
  // Hugging Face names (without "transformer."), Conv1D weights [in,out], row-major.
  std::map<std::string, std::vector<float>> w;

  const std::vector<float>& at(const std::string& name) const { return w.at(name); }

  static void layernorm(std::vector<double>& out, const std::vector<double>& x, int T, int C,
                        const std::vector<float>& g, const std::vector<float>& b, double eps) {
    out.assign(static_cast<size_t>(T) * C, 0.0);
    for (int t = 0; t < T; ++t) {
      double mean = 0, var = 0;
      for (int c = 0; c < C; ++c) mean += x[t * C + c];
      mean /= C;
      for (int c = 0; c < C; ++c) var += (x[t * C + c] - mean) * (x[t * C + c] - mean);
      var /= C;
      const double r = 1.0 / std::sqrt(var + eps);
      for (int c = 0; c < C; ++c) out[t * C + c] = (x[t * C + c] - mean) * r * g[c] + b[c];
    }
  }
  // y [T,N] = x [T,K] W [K,N] + b
  static void conv1d(std::vector<double>& y, const std::vector<double>& x, int T, int K, int N,
                     const std::vector<float>& W, const std::vector<float>& b) {
    y.assign(static_cast<size_t>(T) * N, 0.0);
    for (int t = 0; t < T; ++t)
      for (int n = 0; n < N; ++n) {
        double s = b[n];
        for (int k = 0; k < K; ++k) s += x[t * K + k] * static_cast<double>(W[k * N + n]);
        y[t * N + n] = s;
      }
  }

  // hidden [T,C] after ln_f.
  std::vector<double> forward(const std::vector<int>& ids) const {
    const int T = static_cast<int>(ids.size()), C = n_embd, H = n_head, D = C / H;
    const int I = n_inner;
    const auto& wte = at("wte.weight");
    const auto& wpe = at("wpe.weight");
    std::vector<double> h(static_cast<size_t>(T) * C);
    for (int t = 0; t < T; ++t)
      for (int c = 0; c < C; ++c)
        h[t * C + c] = static_cast<double>(wte[ids[t] * C + c]) + wpe[t * C + c];
    std::vector<double> a, qkv, y(static_cast<size_t>(T) * C), proj, fc, mo;
    for (int l = 0; l < n_layer; ++l) {
      const std::string p = "h." + std::to_string(l) + ".";
      layernorm(a, h, T, C, at(p + "ln_1.weight"), at(p + "ln_1.bias"), eps);
      conv1d(qkv, a, T, C, 3 * C, at(p + "attn.c_attn.weight"), at(p + "attn.c_attn.bias"));
      for (int hd = 0; hd < H; ++hd)
        for (int t = 0; t < T; ++t) {
          std::vector<double> s(t + 1);
          double mx = -1e300;
          for (int u = 0; u <= t; ++u) {
            double dot = 0;
            for (int d = 0; d < D; ++d)
              dot += qkv[t * 3 * C + hd * D + d] * qkv[u * 3 * C + C + hd * D + d];
            s[u] = dot / std::sqrt(static_cast<double>(D));
            mx = std::max(mx, s[u]);
          }
          double z = 0;
          for (int u = 0; u <= t; ++u) z += (s[u] = std::exp(s[u] - mx));
          for (int d = 0; d < D; ++d) {
            double o = 0;
            for (int u = 0; u <= t; ++u) o += s[u] / z * qkv[u * 3 * C + 2 * C + hd * D + d];
            y[t * C + hd * D + d] = o;
          }
        }
      conv1d(proj, y, T, C, C, at(p + "attn.c_proj.weight"), at(p + "attn.c_proj.bias"));
      for (size_t i = 0; i < h.size(); ++i) h[i] += proj[i];
      layernorm(a, h, T, C, at(p + "ln_2.weight"), at(p + "ln_2.bias"), eps);
      conv1d(fc, a, T, C, I, at(p + "mlp.c_fc.weight"), at(p + "mlp.c_fc.bias"));
      for (double& v : fc)
        v = 0.5 * v * (1.0 + std::tanh(std::sqrt(2.0 / M_PI) * (v + 0.044715 * v * v * v)));
      conv1d(mo, fc, T, I, C, at(p + "mlp.c_proj.weight"), at(p + "mlp.c_proj.bias"));
      for (size_t i = 0; i < h.size(); ++i) h[i] += mo[i];
    }
    std::vector<double> out;
    layernorm(out, h, T, C, at("ln_f.weight"), at("ln_f.bias"), eps);
    return out;
  }

  // logits [T,V] = hidden wte^T
  std::vector<double> logits(const std::vector<double>& hidden, int T, int V) const {
    const auto& wte = at("wte.weight");
    const int C = n_embd;
    std::vector<double> out(static_cast<size_t>(T) * V);
    for (int t = 0; t < T; ++t)
      for (int v = 0; v < V; ++v) {
        double s = 0;
        for (int c = 0; c < C; ++c) s += hidden[t * C + c] * wte[v * C + c];
        out[t * V + v] = s;
      }
    return out;
  }
};

}  // namespace vlmhrl::model::testing
