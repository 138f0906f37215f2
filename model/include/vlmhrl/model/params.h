// Parameter registry: named parameters laid out in one contiguous parameter buffer, with a
// gradient buffer of the same layout. Checkpoints save and load by name; the optimizer and
// gradient clipping walk the flat buffers, skipping frozen parameters.
#pragma once

#include <cstdint>
#include <initializer_list>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "vlmhrl/model/arena.h"
#include "vlmhrl/model/tensor.h"

namespace vlmhrl::model {

struct ParamInfo {
  std::string name;
  size_t offset = 0;  // in floats, from the start of the parameter buffer
  int ndim = 0;
  std::array<int64_t, kMaxDims> shape{};
  int64_t numel = 0;
  bool frozen = false;
};

class ParamStore {
 public:
  using Id = int;
  // Declares a parameter (names are unique). Only before finalize().
  Id add(std::string name, std::initializer_list<int64_t> dims);
  // Allocates the parameter and gradient buffers (zero-filled). Offsets are 16-float aligned.
  void finalize();
  bool finalized() const { return finalized_; }

  size_t count() const { return infos_.size(); }
  const ParamInfo& info(Id id) const;
  const std::vector<ParamInfo>& infos() const { return infos_; }
  std::optional<Id> find(std::string_view name) const;
  Id at(std::string_view name) const;  // throws std::out_of_range naming the parameter

  TensorView value(Id id);
  // Read-only values (checkpoint writers on a const model).
  std::span<const float> values(Id id) const;
  // The gradient view, or an empty view when the parameter is frozen: every backward skips an
  // empty gradient output, so a frozen parameter's gradient is never computed.
  TensorView grad(Id id);
  // The gradient view even when frozen (for tests and tools).
  TensorView grad_storage(Id id);

  void set_frozen(Id id, bool frozen);
  // Freezes (or unfreezes) every parameter whose name starts with prefix; returns how many.
  size_t set_frozen_prefix(std::string_view prefix, bool frozen);
  bool frozen(Id id) const { return info(id).frozen; }

  void zero_grad();
  // Flat buffers (size() floats, including alignment padding which stays 0).
  float* data() { return params_.data(); }
  float* grads() { return grads_.data(); }
  size_t size() const { return total_; }
  int64_t num_parameters(bool trainable_only = false) const;

 private:
  std::vector<ParamInfo> infos_;
  FloatBuffer params_, grads_;
  size_t total_ = 0;
  bool finalized_ = false;
};

}  // namespace vlmhrl::model
