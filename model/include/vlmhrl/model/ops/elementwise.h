// Residual add, FiLM modulation and the gated residual
// (docs/design/skill-network.md §1.3, docs/design/flamingo.md §3.4, docs/design/backward.md §5.11,
// §5.13). See ops.h for the conventions.
#pragma once

#include "vlmhrl/model/tensor.h"

namespace vlmhrl::model {

// out = a + b (same number of elements; out may alias a or b).
void residual_forward(TensorView out, TensorView a, TensorView b);
// da += dout; db += dout.
void residual_backward(TensorView da, TensorView db, TensorView dout);

// FiLM on channel-last images: out[n,s,c] = v[n,s,c] * gamma[n,c] + beta[n,c], v [N,S,C]
// (or [N,H,W,C]), gamma, beta [N,C] broadcast over the positions.
void film_forward(TensorView out, TensorView v, TensorView gamma, TensorView beta);
// dv += dout*gamma; dgamma[n,c] += sum_s dout*v; dbeta[n,c] += sum_s dout.
void film_backward(TensorView dv, TensorView dgamma, TensorView dbeta, TensorView dout,
                   TensorView v, TensorView gamma);

// out = x + tanh(alpha) * f, alpha a one-element view (Flamingo's gates).
void gated_residual_forward(TensorView out, TensorView x, TensorView f, TensorView alpha);
// dx += dout; df += tanh(alpha) dout; dalpha += (1 - tanh^2 alpha) sum(dout * f).
void gated_residual_backward(TensorView dx, TensorView df, TensorView dalpha, TensorView dout,
                             TensorView f, TensorView alpha);

}  // namespace vlmhrl::model
