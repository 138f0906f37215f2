// Multi-head scaled dot-product attention (docs/design/flamingo.md §3.2, §3.3, docs/design/gpt2.md
// §4.2, docs/design/backward.md §5.5, §5.6). Scale is 1/sqrt(head_dim). See ops.h for the
// conventions.
#pragma once

#include <cstdint>
#include <span>

#include "vlmhrl/model/tensor.h"

namespace vlmhrl::model {

// Causal self-attention on GPT-2's fused layout.
// qkv [B,T,3C] or [T,3C]: column blocks q | k | v of width C; head h uses columns
// [h*hd, (h+1)*hd) of each block, hd = C / num_heads.
// out [B,T,C] (same rank as qkv): the heads' outputs concatenated (before c_proj).
// att [B,NH,T,T] (or [NH,T,T] when qkv is 2-D): cache of the probabilities P; entries
// above the diagonal are 0.
void causal_attention_forward(TensorView out, TensorView att, TensorView qkv, int num_heads);
void causal_attention_backward(TensorView dqkv, TensorView dout, TensorView qkv, TensorView att,
                               int num_heads);

// Attention of queries to a separate key/value set, with an optional allowed key range per
// query row (Perceiver attention: no ranges; Flamingo masked cross-attention: media ranges).
// q [B,Tq,C] or [Tq,C]; kv [B,Tk,2C] or [Tk,2C]: column blocks k | v; out like q.
// att [B,NH,Tq,Tk]: cache of P, zero outside each row's range.
// key_begin/key_end: B*Tq entries (row b*Tq+t) giving the allowed keys [begin, end) of each
// query row, or both empty for "all keys". A row with an empty range gets P = 0, so its
// output is exactly 0 and it passes no gradient (docs/design/flamingo.md §3.3 step 7).
void cross_attention_forward(TensorView out, TensorView att, TensorView q, TensorView kv,
                             int num_heads, std::span<const int32_t> key_begin = {},
                             std::span<const int32_t> key_end = {});
void cross_attention_backward(TensorView dq, TensorView dkv, TensorView dout, TensorView q,
                              TensorView kv, TensorView att, int num_heads,
                              std::span<const int32_t> key_begin = {},
                              std::span<const int32_t> key_end = {});

}  // namespace vlmhrl::model
