// Multi-head scaled dot-product attention: causal self-attention on GPT-2's fused qkv, and
// attention to a separate key/value set with per-row key ranges (Perceiver, Flamingo masked
// cross-attention). Forward and backward side by side (docs/design/backward.md §5.5, §5.6).
//
// Per (batch b, head h), with s = 1/sqrt(hd) and each query row t allowed keys [lo_t, hi_t):
//   S = s Q K^T [Tq,Tk];  P = softmax over [lo_t, hi_t) of each row, 0 elsewhere;  O = P V.
// Backward:  dV += P^T dO;  dP = dO V^T;  dS = P (dP - rowsum(dP P));  dQ += s dS K;
//            dK += s dS^T Q.
#include "vlmhrl/model/ops/attention.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <string>
#include <vector>

#include "../scratch.h"
#include "vlmhrl/model/gemm.h"
#include "vlmhrl/model/ops/transcendental.h"
#include "vlmhrl/model/threads.h"

namespace vlmhrl::model {

namespace {

enum class Mask { kAll, kCausal, kRanges };

// Pointers are at head 0 of batch 0; head h adds h*hd columns, batch b adds b*bs floats.
struct Operand {
  float* p;
  int64_t bs;  // batch stride (floats)
  int64_t ld;  // row stride (floats)
};

struct Attn {
  int64_t B, Tq, Tk, NH, hd;
  Mask mask;
  const int32_t* kb;
  const int32_t* ke;
  float scale;
  float* att;  // [B,NH,Tq,Tk]

  void range(int64_t b, int64_t t, int64_t& lo, int64_t& hi) const {
    lo = 0, hi = Tk;
    switch (mask) {
      case Mask::kAll:
        break;
      case Mask::kCausal:
        lo = 0, hi = t + 1;
        break;
      case Mask::kRanges:
        lo = kb[b * Tq + t], hi = ke[b * Tq + t];
        break;
    }
  }
};

float* head(const Operand& o, int64_t b, int64_t h, int64_t hd) {
  return o.p + b * o.bs + h * hd;
}

// row[lo, hi) = softmax of itself, 0 elsewhere in [0, Tk); an empty range gives a zero row.
void softmax_in_range(float* row, int64_t lo, int64_t hi, int64_t Tk) {
  if (hi <= lo) {
    std::memset(row, 0, sizeof(float) * static_cast<size_t>(Tk));
    return;
  }
  float m = row[lo];
  for (int64_t s = lo + 1; s < hi; ++s) m = std::max(m, row[s]);
  // The exponentials vectorise (fastmath::exp, within 2 ulp); the sum keeps its order.
  for (int64_t s = lo; s < hi; ++s) row[s] = fastmath::exp(row[s] - m);
  float sum = 0.0f;
  for (int64_t s = lo; s < hi; ++s) sum += row[s];
  const float inv = 1.0f / sum;
  for (int64_t s = 0; s < lo; ++s) row[s] = 0.0f;
  for (int64_t s = lo; s < hi; ++s) row[s] *= inv;
  for (int64_t s = hi; s < Tk; ++s) row[s] = 0.0f;
}

// In place over one row of dP: dS = P (dP - rowsum(dP P)) on [lo, hi), 0 elsewhere.
void softmax_backward_row(float* ds, const float* p, int64_t lo, int64_t hi, int64_t Tk) {
  float dot = 0.0f;
  for (int64_t s = lo; s < hi; ++s) dot += ds[s] * p[s];
  for (int64_t s = 0; s < lo; ++s) ds[s] = 0.0f;
  for (int64_t s = lo; s < hi; ++s) ds[s] = p[s] * (ds[s] - dot);
  for (int64_t s = std::max(hi, lo); s < Tk; ++s) ds[s] = 0.0f;
}

// Prefix masks: every row's keys are [0, hi_t) with hi_t never decreasing down the rows (causal
// attention over a whole sequence; Flamingo's media mask when a token sees every earlier
// image). Key block j is then needed only from row row0[j] on, and the products skip the
// block's earlier rows. Taken where that saves at least a quarter of the work (a training
// history: about half; an incremental step, whose rows all see most keys, stays dense).
constexpr int64_t kKeyBlock = 64;

struct KeyBlocks {
  std::vector<int64_t> row0;  // per key block of kKeyBlock keys: the first row that needs it
  int64_t count = 0;          // blocks needed by some row
};

bool prefix_key_blocks(const Attn& a, int64_t b, KeyBlocks& kb) {
  if (a.mask == Mask::kAll) return false;
  const int64_t nblk = (a.Tk + kKeyBlock - 1) / kKeyBlock;
  kb.row0.assign(static_cast<size_t>(nblk), a.Tq);
  int64_t prev = 0, j = 0, work = 0;
  for (int64_t t = 0; t < a.Tq; ++t) {
    int64_t lo, hi;
    a.range(b, t, lo, hi);
    if (hi <= lo) hi = lo = 0;
    if (lo != 0 || hi < prev) return false;
    prev = hi;
    for (; j < nblk && j * kKeyBlock < hi; ++j) kb.row0[static_cast<size_t>(j)] = t;
  }
  kb.count = j;
  for (int64_t i = 0; i < j; ++i) work += a.Tq - kb.row0[static_cast<size_t>(i)];
  return 4 * work <= 3 * nblk * a.Tq;
}

void attn_forward(const Attn& a, Operand q, Operand k, Operand v, Operand o) {
  parallel_for(a.B * a.NH, 1, [&](int64_t i0, int64_t i1) {
    KeyBlocks kb;
    for (int64_t i = i0; i < i1; ++i) {
      const int64_t b = i / a.NH, h = i % a.NH;
      float* P = a.att + i * a.Tq * a.Tk;
      const float* Q = head(q, b, h, a.hd);
      const float* K = head(k, b, h, a.hd);
      const float* V = head(v, b, h, a.hd);
      float* O = head(o, b, h, a.hd);
      const bool blocked = prefix_key_blocks(a, b, kb);
      if (blocked) {
        for (int64_t j = 0; j < kb.count; ++j) {
          const int64_t r = kb.row0[static_cast<size_t>(j)], k0 = j * kKeyBlock;
          gemm(false, true, a.Tq - r, std::min(kKeyBlock, a.Tk - k0), a.hd, a.scale, Q + r * q.ld,
               q.ld, K + k0 * k.ld, k.ld, 0.0f, P + r * a.Tk + k0, a.Tk);
        }
      } else {
        gemm(false, true, a.Tq, a.Tk, a.hd, a.scale, Q, q.ld, K, k.ld, 0.0f, P, a.Tk);
      }
      for (int64_t t = 0; t < a.Tq; ++t) {  // also zeroes the entries the blocks skipped
        int64_t lo, hi;
        a.range(b, t, lo, hi);
        softmax_in_range(P + t * a.Tk, lo, hi, a.Tk);
      }
      if (!blocked) {
        gemm(false, false, a.Tq, a.hd, a.Tk, 1.0f, P, a.Tk, V, v.ld, 0.0f, O, o.ld);
        continue;
      }
      const int64_t first = kb.count > 0 ? kb.row0[0] : a.Tq;  // rows before see no key
      for (int64_t t = 0; t < first; ++t)
        std::memset(O + t * o.ld, 0, sizeof(float) * static_cast<size_t>(a.hd));
      for (int64_t j = 0; j < kb.count; ++j) {
        const int64_t r = kb.row0[static_cast<size_t>(j)], k0 = j * kKeyBlock;
        gemm(false, false, a.Tq - r, a.hd, std::min(kKeyBlock, a.Tk - k0), 1.0f, P + r * a.Tk + k0,
             a.Tk, V + k0 * v.ld, v.ld, j == 0 ? 0.0f : 1.0f, O + r * o.ld, o.ld);
      }
    }
  });
}

void attn_backward(const Attn& a, Operand q, Operand k, Operand v, Operand dout, Operand dq,
                   Operand dk, Operand dv) {
  parallel_for(a.B * a.NH, 1, [&](int64_t i0, int64_t i1) {
    float* dS = detail::scratch_floats(1, static_cast<size_t>(a.Tq * a.Tk));
    KeyBlocks kb;
    for (int64_t i = i0; i < i1; ++i) {
      const int64_t b = i / a.NH, h = i % a.NH;
      const float* P = a.att + i * a.Tq * a.Tk;
      const float* dO = head(dout, b, h, a.hd);
      const float* Q = head(q, b, h, a.hd);
      const float* K = head(k, b, h, a.hd);
      const float* V = head(v, b, h, a.hd);
      float* dQ = dq.p ? head(dq, b, h, a.hd) : nullptr;
      float* dK = dk.p ? head(dk, b, h, a.hd) : nullptr;
      float* dV = dv.p ? head(dv, b, h, a.hd) : nullptr;
      // Each product over key block j covers rows [r, Tq) of it; one pass covers everything
      // (r = 0, the whole key range) where the mask is not a prefix mask.
      const bool blocked = prefix_key_blocks(a, b, kb);
      const int64_t nblk = blocked ? kb.count : 1;
      auto block = [&](int64_t j, int64_t& r, int64_t& k0, int64_t& n) {
        r = blocked ? kb.row0[static_cast<size_t>(j)] : 0;
        k0 = blocked ? j * kKeyBlock : 0;
        n = blocked ? std::min(kKeyBlock, a.Tk - k0) : a.Tk;
      };
      int64_t r, k0, n;
      for (int64_t j = 0; dV && j < nblk; ++j) {
        block(j, r, k0, n);
        gemm(true, false, n, a.hd, a.Tq - r, 1.0f, P + r * a.Tk + k0, a.Tk, dO + r * dout.ld,
             dout.ld, 1.0f, dV + k0 * dv.ld, dv.ld);
      }
      if (!dQ && !dK) continue;
      for (int64_t j = 0; j < nblk; ++j) {
        block(j, r, k0, n);
        gemm(false, true, a.Tq - r, n, a.hd, 1.0f, dO + r * dout.ld, dout.ld, V + k0 * v.ld, v.ld,
             0.0f, dS + r * a.Tk + k0, a.Tk);
      }
      for (int64_t t = 0; t < a.Tq; ++t) {  // reads only the row's range, which was computed
        int64_t lo, hi;
        a.range(b, t, lo, hi);
        softmax_backward_row(dS + t * a.Tk, P + t * a.Tk, lo, hi, a.Tk);
      }
      for (int64_t j = 0; j < nblk; ++j) {
        block(j, r, k0, n);
        if (dQ) {
          gemm(false, false, a.Tq - r, a.hd, n, a.scale, dS + r * a.Tk + k0, a.Tk, K + k0 * k.ld,
               k.ld, 1.0f, dQ + r * dq.ld, dq.ld);
        }
        if (dK) {
          gemm(true, false, n, a.hd, a.Tq - r, a.scale, dS + r * a.Tk + k0, a.Tk, Q + r * q.ld,
               q.ld, 1.0f, dK + k0 * dk.ld, dk.ld);
        }
      }
    }
  });
}

// Splits [B,T,X] / [T,X] into (B, T, X).
void bt(const char* op, const char* name, TensorView t, int64_t& B, int64_t& T, int64_t& X) {
  check_present(op, name, t);
  if (!(t.ndim == 2 || t.ndim == 3))
    fail_arg(op, std::string(name) + " must be [B,T,X] or [T,X], got " + t.str());
  B = t.ndim == 3 ? t.shape[0] : 1;
  T = t.dim(-2);
  X = t.dim(-1);
}

void check_att(const char* op, TensorView att, int64_t B, int64_t NH, int64_t Tq, int64_t Tk,
               bool batched) {
  if (batched) {
    check_shape(op, "att", att, {B, NH, Tq, Tk});
  } else {
    check_shape(op, "att", att, {NH, Tq, Tk});
  }
}

struct CausalDims {
  int64_t B, T, C, hd;
};

CausalDims check_causal(const char* op, TensorView y, TensorView att, TensorView qkv,
                        int num_heads) {
  int64_t B, T, C3;
  bt(op, "qkv", qkv, B, T, C3);
  if (!(num_heads > 0 && C3 % (3 * num_heads) == 0))
    fail_arg(op, "qkv width " + std::to_string(C3) + " is not 3 * num_heads(" +
                     std::to_string(num_heads) + ") * head_dim");
  const int64_t C = C3 / 3;
  if (qkv.ndim == 3) {
    check_shape(op, "out/dout", y, {B, T, C});
  } else {
    check_shape(op, "out/dout", y, {T, C});
  }
  check_att(op, att, B, num_heads, T, T, qkv.ndim == 3);
  return {B, T, C, C / num_heads};
}

}  // namespace

void causal_attention_forward(TensorView out, TensorView att, TensorView qkv, int num_heads) {
  const auto d = check_causal("causal_attention_forward", out, att, qkv, num_heads);
  const Attn a{d.B,       d.T,     d.T,
               num_heads, d.hd,    Mask::kCausal,
               nullptr,   nullptr, 1.0f / std::sqrt(static_cast<float>(d.hd)),
               att.data};
  const int64_t bs = d.T * 3 * d.C, ld = 3 * d.C;
  attn_forward(a, {qkv.data, bs, ld}, {qkv.data + d.C, bs, ld}, {qkv.data + 2 * d.C, bs, ld},
               {out.data, d.T * d.C, d.C});
}

void causal_attention_backward(TensorView dqkv, TensorView dout, TensorView qkv, TensorView att,
                               int num_heads) {
  if (dqkv.empty()) return;
  const auto d = check_causal("causal_attention_backward", dout, att, qkv, num_heads);
  check_same_shape("causal_attention_backward", "dqkv", dqkv, "qkv", qkv);
  const Attn a{d.B,       d.T,     d.T,
               num_heads, d.hd,    Mask::kCausal,
               nullptr,   nullptr, 1.0f / std::sqrt(static_cast<float>(d.hd)),
               att.data};
  const int64_t bs = d.T * 3 * d.C, ld = 3 * d.C;
  attn_backward(a, {qkv.data, bs, ld}, {qkv.data + d.C, bs, ld}, {qkv.data + 2 * d.C, bs, ld},
                {dout.data, d.T * d.C, d.C}, {dqkv.data, bs, ld}, {dqkv.data + d.C, bs, ld},
                {dqkv.data + 2 * d.C, bs, ld});
}

namespace {

struct CrossDims {
  int64_t B, Tq, Tk, C, hd;
};

CrossDims check_cross(const char* op, TensorView y, TensorView att, TensorView q, TensorView kv,
                      int num_heads, std::span<const int32_t> kb, std::span<const int32_t> ke) {
  int64_t B, Tq, C, Bk, Tk, C2;
  bt(op, "q", q, B, Tq, C);
  bt(op, "kv", kv, Bk, Tk, C2);
  if (!(kv.ndim == q.ndim && Bk == B && C2 == 2 * C))
    fail_arg(op, "kv " + kv.str() + " must be [B,Tk,2C] for q " + q.str());
  if (!(num_heads > 0 && C % num_heads == 0))
    fail_arg(op, "q width " + std::to_string(C) + " is not a multiple of num_heads " +
                     std::to_string(num_heads));
  check_same_shape(op, "out/dout", y, "q", q);
  check_att(op, att, B, num_heads, Tq, Tk, q.ndim == 3);
  if (!(kb.size() == ke.size() && (kb.empty() || static_cast<int64_t>(kb.size()) == B * Tq)))
    fail_arg(op, "key_begin/key_end must both be empty or hold B*Tq = " + std::to_string(B * Tq) +
                     " entries");
  for (size_t i = 0; i < kb.size(); ++i) {
    if (!(kb[i] >= 0 && kb[i] <= ke[i] && ke[i] <= Tk))
      fail_arg(op, "key range [" + std::to_string(kb[i]) + "," + std::to_string(ke[i]) +
                       ") of row " + std::to_string(i) + " is outside [0," + std::to_string(Tk) +
                       ")");
  }
  return {B, Tq, Tk, C, C / num_heads};
}

}  // namespace

void cross_attention_forward(TensorView out, TensorView att, TensorView q, TensorView kv,
                             int num_heads, std::span<const int32_t> key_begin,
                             std::span<const int32_t> key_end) {
  const auto d =
      check_cross("cross_attention_forward", out, att, q, kv, num_heads, key_begin, key_end);
  const Attn a{d.B,
               d.Tq,
               d.Tk,
               num_heads,
               d.hd,
               key_begin.empty() ? Mask::kAll : Mask::kRanges,
               key_begin.data(),
               key_end.data(),
               1.0f / std::sqrt(static_cast<float>(d.hd)),
               att.data};
  const int64_t kbs = d.Tk * 2 * d.C;
  attn_forward(a, {q.data, d.Tq * d.C, d.C}, {kv.data, kbs, 2 * d.C}, {kv.data + d.C, kbs, 2 * d.C},
               {out.data, d.Tq * d.C, d.C});
}

void cross_attention_backward(TensorView dq, TensorView dkv, TensorView dout, TensorView q,
                              TensorView kv, TensorView att, int num_heads,
                              std::span<const int32_t> key_begin,
                              std::span<const int32_t> key_end) {
  if (dq.empty() && dkv.empty()) return;
  const auto d =
      check_cross("cross_attention_backward", dout, att, q, kv, num_heads, key_begin, key_end);
  if (!dq.empty()) check_same_shape("cross_attention_backward", "dq", dq, "q", q);
  if (!dkv.empty()) check_same_shape("cross_attention_backward", "dkv", dkv, "kv", kv);
  const Attn a{d.B,
               d.Tq,
               d.Tk,
               num_heads,
               d.hd,
               key_begin.empty() ? Mask::kAll : Mask::kRanges,
               key_begin.data(),
               key_end.data(),
               1.0f / std::sqrt(static_cast<float>(d.hd)),
               att.data};
  const int64_t qbs = d.Tq * d.C, kbs = d.Tk * 2 * d.C;
  float* dkv_p = dkv.empty() ? nullptr : dkv.data;
  attn_backward(a, {q.data, qbs, d.C}, {kv.data, kbs, 2 * d.C}, {kv.data + d.C, kbs, 2 * d.C},
                {dout.data, qbs, d.C}, {dq.empty() ? nullptr : dq.data, qbs, d.C},
                {dkv_p, kbs, 2 * d.C}, {dkv_p ? dkv_p + d.C : nullptr, kbs, 2 * d.C});
}

}  // namespace vlmhrl::model
