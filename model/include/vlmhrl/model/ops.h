// The engine's ops. Conventions shared by every op:
// - Arguments are TensorViews (float32, contiguous, row-major); integer inputs are spans.
// - Shapes are checked on entry; a mismatch throws std::invalid_argument naming the op, the
//   argument and the shapes.
// - Ops that work per row flatten leading dimensions, so [T,C] and [B,T,C] both work.
// - Forward functions overwrite their outputs (and caches). Backward functions ADD (+=) into
//   every gradient output, input gradients included (residual streams and shared weights
//   just work); zero gradient buffers before a backward pass. An empty gradient view is
//   skipped: that is how frozen parameters (ParamStore::grad) cost nothing.
// - Caches written by a forward and read by its backward (layernorm mean/rstd, attention
//   probabilities, im2col columns, ...) are caller-provided, typically from an Arena.
//   Temporaries that are not caches use per-thread grow-only scratch: no heap allocation
//   after the first call at a given size.
#pragma once

#include "vlmhrl/model/ops/activation.h"
#include "vlmhrl/model/ops/attention.h"
#include "vlmhrl/model/ops/batchnorm.h"
#include "vlmhrl/model/ops/categorical.h"
#include "vlmhrl/model/ops/conv.h"
#include "vlmhrl/model/ops/cross_entropy.h"
#include "vlmhrl/model/ops/dropout.h"
#include "vlmhrl/model/ops/elementwise.h"
#include "vlmhrl/model/ops/embedding.h"
#include "vlmhrl/model/ops/layernorm.h"
#include "vlmhrl/model/ops/linear.h"
#include "vlmhrl/model/ops/pool.h"
#include "vlmhrl/model/ops/ppo.h"
#include "vlmhrl/model/ops/rnn.h"
#include "vlmhrl/model/ops/winograd.h"
