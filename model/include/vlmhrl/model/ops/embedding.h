// Embedding lookup (docs/design/backward.md §5.15). See ops.h for the conventions.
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

// BabyAI's bag-of-words image embedding (docs/design/skill-network.md §1.2 step 1,
// docs/design/flamingo.md §3.6 step 2), channel-last. image: R*K bytes, one cell per row of
// out (K bytes per cell: the 7x7x3 symbolic view has K = 3). out [..., C] with R rows:
// out[r, :] = sum_k table[image[r*K + k] + k*max_value, :], table [V,C] with every index
// below V.
void bow_embedding_forward(TensorView out, std::span<const uint8_t> image, TensorView table,
                           int64_t max_value = 147);
// dtable[image[r*K + k] + k*max_value, :] += dout[r, :] for every k.
void bow_embedding_backward(TensorView dtable, TensorView dout, std::span<const uint8_t> image,
                            int64_t max_value = 147);

}  // namespace vlmhrl::model
