// Embedding lookup (models.md 5.15). See ops.h for the conventions.
#pragma once

#include <cstdint>
#include <span>

#include "vlmhrl/model/tensor.h"

namespace vlmhrl::model {

// out [N, C] (any leading shape with N rows) = table [V, C] rows ids[0..N). Ids must lie in
// [0, V). accumulate = true adds into out instead (e.g. token + position embeddings).
void embedding_forward(TensorView out, std::span<const int32_t> ids, TensorView table,
                       bool accumulate = false);
// dtable[ids[n]] += dout[n] (scatter-add; repeated ids accumulate).
void embedding_backward(TensorView dtable, TensorView dout, std::span<const int32_t> ids);

}  // namespace vlmhrl::model
