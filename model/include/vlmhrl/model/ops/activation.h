// Elementwise activations (models.md 5.3, 5.14). Any shape; out may alias inp in forward.
// See ops.h for the conventions.
#pragma once

#include "vlmhrl/model/tensor.h"

namespace vlmhrl::model {

// kErf: exact GELU 0.5 x (1 + erf(x / sqrt 2)) (Flamingo FeedForward).
// kTanh: GPT-2's gelu_new 0.5 x (1 + tanh(sqrt(2/pi) (x + 0.044715 x^3))).
enum class GeluKind { kErf, kTanh };

void gelu_forward(TensorView out, TensorView inp, GeluKind kind);
void gelu_backward(TensorView dinp, TensorView dout, TensorView inp, GeluKind kind);

// relu/tanh/sigmoid backward read the forward OUTPUT (so the forward may run in place).
void relu_forward(TensorView out, TensorView inp);
void relu_backward(TensorView dinp, TensorView dout, TensorView out);
void tanh_forward(TensorView out, TensorView inp);
void tanh_backward(TensorView dinp, TensorView dout, TensorView out);
void sigmoid_forward(TensorView out, TensorView inp);
void sigmoid_backward(TensorView dinp, TensorView dout, TensorView out);

}  // namespace vlmhrl::model
