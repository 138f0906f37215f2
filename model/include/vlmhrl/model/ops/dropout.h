// Inverted dropout with a counter-based seeded mask: element i is dropped iff a hash of
// (seed, i) falls below p, so the mask depends on the seed only (not on threads or order).
// See ops.h for the conventions.
#pragma once

#include <cstdint>

#include "vlmhrl/model/tensor.h"

namespace vlmhrl::model {

// mask (same numel as inp): 0 or 1/(1-p); out = inp * mask. p in [0, 1).
void dropout_forward(TensorView out, TensorView mask, TensorView inp, float p, uint64_t seed);
// dinp += dout * mask.
void dropout_backward(TensorView dinp, TensorView dout, TensorView mask);

}  // namespace vlmhrl::model
