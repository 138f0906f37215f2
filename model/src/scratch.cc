#include "scratch.h"

#include <array>

#include "vlmhrl/model/arena.h"

namespace vlmhrl::model::detail {

float* scratch_floats(int slot, size_t n) {
  thread_local std::array<FloatBuffer, 4> buffers;
  FloatBuffer& b = buffers.at(static_cast<size_t>(slot));
  if (b.size() < n) b = FloatBuffer(n + n / 4);
  return b.data();
}

}  // namespace vlmhrl::model::detail
