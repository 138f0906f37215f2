// GRU over a sequence and the LSTM cell, PyTorch conventions (docs/design/skill-network.md §1.4,
// docs/design/backward.md §5.8, §5.9). See ops.h for the conventions.
#pragma once

#include <cstdint>
#include <span>

#include "vlmhrl/model/tensor.h"

namespace vlmhrl::model {

// GRU, batch first, gate rows r, z, n:
//   r = s(W_ir x + b_ir + W_hr h + b_hr), z = s(W_iz x + b_iz + W_hz h + b_hz),
//   n = tanh(W_in x + b_in + r (W_hn h + b_hn)), h' = (1-z) n + z h.
// x [B,L,I]; h0 [B,H] (empty = zeros); w_ih [3H,I], w_hh [3H,H], b_ih, b_hh [3H] (may be
// empty). out [B,L,H]: the hidden state after every step. cache [B,L,4H]: r, z, n and
// W_hn h + b_hn of every step.
void gru_forward(TensorView out, TensorView cache, TensorView x, TensorView h0, TensorView w_ih,
                 TensorView w_hh, TensorView b_ih, TensorView b_hh);
// Backpropagation through time from dout [B,L,H] (gradient w.r.t. every step's output).
void gru_backward(TensorView dx, TensorView dh0, TensorView dw_ih, TensorView dw_hh,
                  TensorView db_ih, TensorView db_hh, TensorView dout, TensorView cache,
                  TensorView x, TensorView h0, TensorView out, TensorView w_ih, TensorView w_hh);

// out [B,H] = seq [B,L,H] at step lengths[b]-1 (BabyAI's instruction readout); lengths in
// [1, L].
void sequence_last_forward(TensorView out, TensorView seq, std::span<const int32_t> lengths);
void sequence_last_backward(TensorView dseq, TensorView dout, std::span<const int32_t> lengths);

// LSTMCell, gate rows i, f, g, o: a = W_ih x + b_ih + W_hh h + b_hh;
//   c' = s(a_f) c + s(a_i) tanh(a_g); h' = s(a_o) tanh(c').
// x [B,I], h, c [B,H]; w_ih [4H,I], w_hh [4H,H], b_ih, b_hh [4H] (may be empty).
// h_out, c_out [B,H]; gates [B,4H]: cache of the activated i, f, g, o.
void lstm_cell_forward(TensorView h_out, TensorView c_out, TensorView gates, TensorView x,
                       TensorView h, TensorView c, TensorView w_ih, TensorView w_hh,
                       TensorView b_ih, TensorView b_hh);
// dh_out, dc_out may be empty (no gradient arrives there).
void lstm_cell_backward(TensorView dx, TensorView dh, TensorView dc, TensorView dw_ih,
                        TensorView dw_hh, TensorView db_ih, TensorView db_hh, TensorView dh_out,
                        TensorView dc_out, TensorView gates, TensorView x, TensorView h,
                        TensorView c, TensorView c_out, TensorView w_ih, TensorView w_hh);

}  // namespace vlmhrl::model
