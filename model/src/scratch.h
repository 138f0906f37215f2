// Per-thread grow-only scratch for op temporaries that are not caches. Grows during warm-up,
// then never allocates again at the same sizes.
#pragma once

#include <cstddef>
#include <vector>

namespace vlmhrl::model::detail {

// slot distinguishes independent temporaries used at the same time by one op.
float* scratch_floats(int slot, size_t n);

}  // namespace vlmhrl::model::detail
