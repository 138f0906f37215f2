// GRU over a sequence and the LSTM cell (docs/design/skill-network.md §1.4, docs/design/backward.md
// §5.8, §5.9). The input projections of all steps are one GEMM; only the hidden-side products run
// step by step.
#include "vlmhrl/model/ops/rnn.h"

#include <cmath>
#include <cstring>
#include <string>

#include "../scratch.h"
#include "vlmhrl/model/gemm.h"

namespace vlmhrl::model {

namespace {

inline float sigm(float x) {
  return 1.0f / (1.0f + std::exp(-x));
}

// dst rows [R, W] = bias (or 0).
void fill_bias(float* dst, int64_t R, int64_t W, TensorView bias) {
  for (int64_t r = 0; r < R; ++r) {
    float* d = dst + r * W;
    if (bias.empty()) {
      std::memset(d, 0, sizeof(float) * static_cast<size_t>(W));
    } else {
      std::memcpy(d, bias.data, sizeof(float) * static_cast<size_t>(W));
    }
  }
}

void add_col_sums(TensorView dbias, const float* g, int64_t R, int64_t W, int64_t ld) {
  if (dbias.empty()) return;
  for (int64_t r = 0; r < R; ++r) {
    for (int64_t c = 0; c < W; ++c) dbias.data[c] += g[r * ld + c];
  }
}

struct RnnDims {
  int64_t B, L, I, H;
};

RnnDims check_gru(const char* op, TensorView out, TensorView cache, TensorView x, TensorView h0,
                  TensorView w_ih, TensorView w_hh, TensorView b_ih, TensorView b_hh) {
  check_shape(op, "x", x, {-1, -1, -1});
  check_shape(op, "w_hh", w_hh, {-1, -1});
  const int64_t B = x.shape[0], L = x.shape[1], I = x.shape[2], H = w_hh.shape[1];
  check_shape(op, "w_hh", w_hh, {3 * H, H});
  check_shape(op, "w_ih", w_ih, {3 * H, I});
  if (!b_ih.empty()) check_numel(op, "b_ih", b_ih, 3 * H);
  if (!b_hh.empty()) check_numel(op, "b_hh", b_hh, 3 * H);
  if (!h0.empty()) check_shape(op, "h0", h0, {B, H});
  check_shape(op, "out", out, {B, L, H});
  check_shape(op, "cache", cache, {B, L, 4 * H});
  return {B, L, I, H};
}

}  // namespace

void gru_forward(TensorView out, TensorView cache, TensorView x, TensorView h0, TensorView w_ih,
                 TensorView w_hh, TensorView b_ih, TensorView b_hh) {
  const auto d = check_gru("gru_forward", out, cache, x, h0, w_ih, w_hh, b_ih, b_hh);
  const int64_t B = d.B, L = d.L, H = d.H, G = 3 * H;
  // gi [B*L, 3H] = x W_ih^T + b_ih for every step at once.
  float* gi = detail::scratch_floats(0, static_cast<size_t>(B * L * G));
  fill_bias(gi, B * L, G, b_ih);
  gemm(false, true, B * L, G, d.I, 1.0f, x.data, d.I, w_ih.data, d.I, 1.0f, gi, G);
  float* gh = detail::scratch_floats(1, static_cast<size_t>(B * G));
  for (int64_t t = 0; t < L; ++t) {
    // h_prev rows: h0 (or zeros) at t = 0, else out[:, t-1] (row stride L*H).
    const float* hp = t > 0 ? out.data + (t - 1) * H : (h0.empty() ? nullptr : h0.data);
    const int64_t ldh = t > 0 ? L * H : H;
    fill_bias(gh, B, G, b_hh);
    if (hp) gemm(false, true, B, G, H, 1.0f, hp, ldh, w_hh.data, H, 1.0f, gh, G);
    for (int64_t b = 0; b < B; ++b) {
      const float* a = gi + (b * L + t) * G;
      const float* c = gh + b * G;
      float* cch = cache.data + (b * L + t) * 4 * H;
      float* h = out.data + (b * L + t) * H;
      for (int64_t j = 0; j < H; ++j) {
        const float r = sigm(a[j] + c[j]);
        const float z = sigm(a[H + j] + c[H + j]);
        const float hn = c[2 * H + j];
        const float n = std::tanh(a[2 * H + j] + r * hn);
        const float hprev = hp ? hp[b * ldh + j] : 0.0f;
        h[j] = (1.0f - z) * n + z * hprev;
        cch[j] = r;
        cch[H + j] = z;
        cch[2 * H + j] = n;
        cch[3 * H + j] = hn;
      }
    }
  }
}

// Per step, from the top: dn = dh (1-z); dz = dh (h-n); da_n = dn (1-n^2); da_r = da_n hn r(1-r);
// da_z = dz z(1-z); input side [da_r, da_z, da_n], hidden side [da_r, da_z, da_n r];
// dh_prev = dh z + (hidden side) W_hh. Only dh_prev runs step by step: the weight and bias
// gradients of both sides are one product each over all B*L rows at the end.
void gru_backward(TensorView dx, TensorView dh0, TensorView dw_ih, TensorView dw_hh,
                  TensorView db_ih, TensorView db_hh, TensorView dout, TensorView cache,
                  TensorView x, TensorView h0, TensorView out, TensorView w_ih, TensorView w_hh) {
  const char* op = "gru_backward";
  const auto d = check_gru(op, out, cache, x, h0, w_ih, w_hh, TensorView(), TensorView());
  check_same_shape(op, "dout", dout, "out", out);
  if (!dx.empty()) check_same_shape(op, "dx", dx, "x", x);
  if (!dh0.empty()) check_shape(op, "dh0", dh0, {d.B, d.H});
  if (!dw_ih.empty()) check_same_shape(op, "dw_ih", dw_ih, "w_ih", w_ih);
  if (!dw_hh.empty()) check_same_shape(op, "dw_hh", dw_hh, "w_hh", w_hh);
  if (!db_ih.empty()) check_numel(op, "db_ih", db_ih, 3 * d.H);
  if (!db_hh.empty()) check_numel(op, "db_hh", db_hh, 3 * d.H);
  const int64_t B = d.B, L = d.L, H = d.H, G = 3 * H;
  float* dgi = detail::scratch_floats(0, static_cast<size_t>(B * L * G));  // [B*L, 3H]
  float* dgh = detail::scratch_floats(1, static_cast<size_t>(B * L * G));  // [B*L, 3H]
  float* dh = detail::scratch_floats(2, static_cast<size_t>(2 * B * H));
  float* dh_next = dh + B * H;
  std::memset(dh_next, 0, sizeof(float) * static_cast<size_t>(B * H));
  for (int64_t t = L - 1; t >= 0; --t) {
    const float* hp = t > 0 ? out.data + (t - 1) * H : (h0.empty() ? nullptr : h0.data);
    const int64_t ldh = t > 0 ? L * H : H;
    for (int64_t b = 0; b < B; ++b) {
      const float* cch = cache.data + (b * L + t) * 4 * H;
      const float* g = dout.data + (b * L + t) * H;
      float* gi = dgi + (b * L + t) * G;
      float* gh = dgh + (b * L + t) * G;
      for (int64_t j = 0; j < H; ++j) {
        const float r = cch[j], z = cch[H + j], n = cch[2 * H + j], hn = cch[3 * H + j];
        const float hprev = hp ? hp[b * ldh + j] : 0.0f;
        const float dhj = g[j] + dh_next[b * H + j];
        const float da_n = dhj * (1.0f - z) * (1.0f - n * n);
        const float da_r = da_n * hn * r * (1.0f - r);
        const float da_z = dhj * (hprev - n) * z * (1.0f - z);
        gi[j] = da_r;
        gi[H + j] = da_z;
        gi[2 * H + j] = da_n;
        gh[j] = da_r;
        gh[H + j] = da_z;
        gh[2 * H + j] = da_n * r;
        dh[b * H + j] = dhj * z;
      }
    }
    if (t == 0 && dh0.empty()) break;  // nothing reads h0's gradient
    // dh_prev = dh z + gh W_hh  [B,3H] x [3H,H]; the step's rows of dgh have stride L*3H.
    gemm(false, false, B, H, G, 1.0f, dgh + t * G, L * G, w_hh.data, H, 1.0f, dh, H);
    std::memcpy(dh_next, dh, sizeof(float) * static_cast<size_t>(B * H));
  }
  if (!dh0.empty()) {
    for (int64_t i = 0; i < B * H; ++i) dh0.data[i] += dh_next[i];
  }
  const int64_t R = B * L;
  if (!dx.empty()) {
    gemm(false, false, R, d.I, G, 1.0f, dgi, G, w_ih.data, d.I, 1.0f, dx.data, d.I);
  }
  if (!dw_ih.empty()) {
    gemm(true, false, G, d.I, R, 1.0f, dgi, G, x.data, d.I, 1.0f, dw_ih.data, d.I);
  }
  add_col_sums(db_ih, dgi, R, G, G);
  if (!dw_hh.empty()) {  // rows of h_prev: h0 (or zeros) at t = 0, else out[:, t-1]
    float* hprev = detail::scratch_floats(3, static_cast<size_t>(R * H));
    for (int64_t b = 0; b < B; ++b) {
      for (int64_t t = 0; t < L; ++t) {
        float* dst = hprev + (b * L + t) * H;
        const float* src =
            t > 0 ? out.data + (b * L + t - 1) * H : (h0.empty() ? nullptr : h0.data + b * H);
        if (src) {
          std::memcpy(dst, src, sizeof(float) * static_cast<size_t>(H));
        } else {
          std::memset(dst, 0, sizeof(float) * static_cast<size_t>(H));
        }
      }
    }
    gemm(true, false, G, H, R, 1.0f, dgh, G, hprev, H, 1.0f, dw_hh.data, H);
  }
  add_col_sums(db_hh, dgh, R, G, G);
}

void sequence_last_forward(TensorView out, TensorView seq, std::span<const int32_t> lengths) {
  const char* op = "sequence_last_forward";
  check_shape(op, "seq", seq, {-1, -1, -1});
  const int64_t B = seq.shape[0], L = seq.shape[1], H = seq.shape[2];
  check_shape(op, "out", out, {B, H});
  if (!(static_cast<int64_t>(lengths.size()) == B)) fail_arg(op, "lengths must hold B entries");
  for (int64_t b = 0; b < B; ++b) {
    const int32_t len = lengths[static_cast<size_t>(b)];
    if (!(len >= 1 && len <= L))
      fail_arg(op, "length " + std::to_string(len) + " of row " + std::to_string(b) +
                       " is outside [1," + std::to_string(L) + "]");
    std::memcpy(out.data + b * H, seq.data + (b * L + len - 1) * H,
                sizeof(float) * static_cast<size_t>(H));
  }
}

void sequence_last_backward(TensorView dseq, TensorView dout, std::span<const int32_t> lengths) {
  if (dseq.empty()) return;
  const char* op = "sequence_last_backward";
  check_shape(op, "dseq", dseq, {-1, -1, -1});
  const int64_t B = dseq.shape[0], L = dseq.shape[1], H = dseq.shape[2];
  check_shape(op, "dout", dout, {B, H});
  if (!(static_cast<int64_t>(lengths.size()) == B)) fail_arg(op, "lengths must hold B entries");
  for (int64_t b = 0; b < B; ++b) {
    const int32_t len = lengths[static_cast<size_t>(b)];
    if (!(len >= 1 && len <= L)) fail_arg(op, "length " + std::to_string(len) + " out of range");
    float* dst = dseq.data + (b * L + len - 1) * H;
    for (int64_t j = 0; j < H; ++j) dst[j] += dout.data[b * H + j];
  }
}

namespace {

RnnDims check_lstm(const char* op, TensorView x, TensorView h, TensorView c, TensorView gates,
                   TensorView w_ih, TensorView w_hh, TensorView b_ih, TensorView b_hh) {
  check_shape(op, "x", x, {-1, -1});
  check_shape(op, "h", h, {x.shape[0], -1});
  const int64_t B = x.shape[0], I = x.shape[1], H = h.shape[1];
  check_shape(op, "c", c, {B, H});
  check_shape(op, "gates", gates, {B, 4 * H});
  check_shape(op, "w_ih", w_ih, {4 * H, I});
  check_shape(op, "w_hh", w_hh, {4 * H, H});
  if (!b_ih.empty()) check_numel(op, "b_ih", b_ih, 4 * H);
  if (!b_hh.empty()) check_numel(op, "b_hh", b_hh, 4 * H);
  return {B, 1, I, H};
}

}  // namespace

void lstm_cell_forward(TensorView h_out, TensorView c_out, TensorView gates, TensorView x,
                       TensorView h, TensorView c, TensorView w_ih, TensorView w_hh,
                       TensorView b_ih, TensorView b_hh) {
  const char* op = "lstm_cell_forward";
  const auto d = check_lstm(op, x, h, c, gates, w_ih, w_hh, b_ih, b_hh);
  check_same_shape(op, "h_out", h_out, "h", h);
  check_same_shape(op, "c_out", c_out, "c", c);
  const int64_t B = d.B, H = d.H, G = 4 * H;
  float* a = gates.data;
  fill_bias(a, B, G, b_ih);
  gemm(false, true, B, G, d.I, 1.0f, x.data, d.I, w_ih.data, d.I, 1.0f, a, G);
  if (!b_hh.empty()) {
    for (int64_t r = 0; r < B; ++r) {
      for (int64_t k = 0; k < G; ++k) a[r * G + k] += b_hh.data[k];
    }
  }
  gemm(false, true, B, G, H, 1.0f, h.data, H, w_hh.data, H, 1.0f, a, G);
  for (int64_t b = 0; b < B; ++b) {
    float* g = a + b * G;
    for (int64_t j = 0; j < H; ++j) {
      const float i = sigm(g[j]), f = sigm(g[H + j]), gg = std::tanh(g[2 * H + j]),
                  o = sigm(g[3 * H + j]);
      g[j] = i;
      g[H + j] = f;
      g[2 * H + j] = gg;
      g[3 * H + j] = o;
      const float cn = f * c.data[b * H + j] + i * gg;
      c_out.data[b * H + j] = cn;
      h_out.data[b * H + j] = o * std::tanh(cn);
    }
  }
}

// dc_tot = dc' + dh' o (1 - tanh^2 c'); do = dh' tanh c'; di = dc_tot g; df = dc_tot c;
// dg = dc_tot i; dc += dc_tot f; da = [di i(1-i), df f(1-f), dg (1-g^2), do o(1-o)].
void lstm_cell_backward(TensorView dx, TensorView dh, TensorView dc, TensorView dw_ih,
                        TensorView dw_hh, TensorView db_ih, TensorView db_hh, TensorView dh_out,
                        TensorView dc_out, TensorView gates, TensorView x, TensorView h,
                        TensorView c, TensorView c_out, TensorView w_ih, TensorView w_hh) {
  const char* op = "lstm_cell_backward";
  const auto d = check_lstm(op, x, h, c, gates, w_ih, w_hh, db_ih, db_hh);
  check_same_shape(op, "c_out", c_out, "c", c);
  if (!dh_out.empty()) check_same_shape(op, "dh_out", dh_out, "h", h);
  if (!dc_out.empty()) check_same_shape(op, "dc_out", dc_out, "c", c);
  if (!dx.empty()) check_same_shape(op, "dx", dx, "x", x);
  if (!dh.empty()) check_same_shape(op, "dh", dh, "h", h);
  if (!dc.empty()) check_same_shape(op, "dc", dc, "c", c);
  if (!dw_ih.empty()) check_same_shape(op, "dw_ih", dw_ih, "w_ih", w_ih);
  if (!dw_hh.empty()) check_same_shape(op, "dw_hh", dw_hh, "w_hh", w_hh);
  const int64_t B = d.B, H = d.H, G = 4 * H;
  float* da = detail::scratch_floats(0, static_cast<size_t>(B * G));
  for (int64_t b = 0; b < B; ++b) {
    const float* g = gates.data + b * G;
    float* a = da + b * G;
    for (int64_t j = 0; j < H; ++j) {
      const float i = g[j], f = g[H + j], gg = g[2 * H + j], o = g[3 * H + j];
      const float tc = std::tanh(c_out.data[b * H + j]);
      const float dho = dh_out.empty() ? 0.0f : dh_out.data[b * H + j];
      const float dct =
          (dc_out.empty() ? 0.0f : dc_out.data[b * H + j]) + dho * o * (1.0f - tc * tc);
      a[j] = dct * gg * i * (1.0f - i);
      a[H + j] = dct * c.data[b * H + j] * f * (1.0f - f);
      a[2 * H + j] = dct * i * (1.0f - gg * gg);
      a[3 * H + j] = dho * tc * o * (1.0f - o);
      if (!dc.empty()) dc.data[b * H + j] += dct * f;
    }
  }
  if (!dx.empty()) gemm(false, false, B, d.I, G, 1.0f, da, G, w_ih.data, d.I, 1.0f, dx.data, d.I);
  if (!dh.empty()) gemm(false, false, B, H, G, 1.0f, da, G, w_hh.data, H, 1.0f, dh.data, H);
  if (!dw_ih.empty()) {
    gemm(true, false, G, d.I, B, 1.0f, da, G, x.data, d.I, 1.0f, dw_ih.data, d.I);
  }
  if (!dw_hh.empty()) gemm(true, false, G, H, B, 1.0f, da, G, h.data, H, 1.0f, dw_hh.data, H);
  add_col_sums(db_ih, da, B, G, G);
  add_col_sums(db_hh, da, B, G, G);
}

}  // namespace vlmhrl::model
