// Small helpers shared by the Flamingo modules' sources.
#pragma once

#include <cstring>
#include <string>

#include "vlmhrl/model/flamingo/modules.h"
#include "vlmhrl/model/ops.h"

namespace vlmhrl::model::flamingo::detail {

inline LayerNormIds add_layernorm(ParamStore& s, const std::string& name, int64_t d) {
  return {s.add(name + ".weight", {d}), s.add(name + ".bias", {d})};
}
inline void init_layernorm(ParamStore& s, const LayerNormIds& ln) {
  init_constant(s.value(ln.w), 1.0f);
  init_constant(s.value(ln.b), 0.0f);
}
// PyTorch's Linear default for a weight [out, in].
inline void init_linear(ParamStore& s, ParamStore::Id w, Rng& rng) {
  TensorView v = s.value(w);
  init_fan_in_uniform(v, rng, v.dim(-1));
}
inline void copy_into(TensorView dst, TensorView src) {
  std::memcpy(dst.data, src.data, static_cast<size_t>(src.numel()) * sizeof(float));
}
inline TensorView copy_of(TensorView src, Arena& arena) {
  TensorView t = arena.alloc({src.numel()});
  copy_into(t, src);
  t.ndim = src.ndim;
  t.shape = src.shape;
  return t;
}
// The same data viewed with a new shape.
inline TensorView as(TensorView t, std::initializer_list<int64_t> dims) {
  return t.reshape(dims);
}

}  // namespace vlmhrl::model::flamingo::detail
