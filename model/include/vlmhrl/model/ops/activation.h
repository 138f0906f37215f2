// Elementwise activations (docs/design/backward.md §5.3, §5.14). Any shape; out may alias inp in
// forward. See ops.h for the conventions.
#pragma once

#include "vlmhrl/model/tensor.h"

namespace vlmhrl::model {

// kErf: exact GELU 0.5 x (1 + erf(x / sqrt 2)) (Flamingo FeedForward).
// kTanh: GPT-2's gelu_new 0.5 x (1 + tanh(sqrt(2/pi) (x + 0.044715 x^3))).
enum class GeluKind { kErf, kTanh };

// With t (inp's shape) the forward also stores the transcendental term (erf(x / sqrt 2) or the
// tanh) and the backward reads it instead of recomputing it: the same value, so the gradient is
// bitwise the same with or without t (the erff / tanhf calls are most of the op's time).
void gelu_forward(TensorView out, TensorView inp, GeluKind kind, TensorView t = {});
void gelu_backward(TensorView dinp, TensorView dout, TensorView inp, GeluKind kind,
                   TensorView t = {});
// dinp = dout * gelu'(inp), overwriting dinp, which may alias dout (the += convention's
// exception for a fresh buffer: no memset, or no buffer at all in place). The values are those
// of gelu_backward into a zeroed dinp.
void gelu_backward_set(TensorView dinp, TensorView dout, TensorView inp, GeluKind kind,
                       TensorView t = {});

// relu/tanh backward read the forward OUTPUT (so the forward may run in place).
void relu_forward(TensorView out, TensorView inp);
void relu_backward(TensorView dinp, TensorView dout, TensorView out);
// dinp = dout [out > 0], overwriting dinp, which may alias dout (the += convention's exception:
// the values of relu_backward into a zeroed dinp, computed in place with no memset).
void relu_backward_set(TensorView dinp, TensorView dout, TensorView out);
void tanh_forward(TensorView out, TensorView inp);
void tanh_backward(TensorView dinp, TensorView dout, TensorView out);

}  // namespace vlmhrl::model
