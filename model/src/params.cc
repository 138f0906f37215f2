#include "vlmhrl/model/params.h"

#include <cmath>
#include <cstring>
#include <stdexcept>

namespace vlmhrl::model {

ParamStore::Id ParamStore::add(std::string name, std::initializer_list<int64_t> dims) {
  if (finalized_) throw std::logic_error("ParamStore::add(" + name + ") after finalize()");
  if (find(name)) throw std::invalid_argument("ParamStore::add: duplicate parameter " + name);
  TensorView shape(nullptr, dims);
  ParamInfo p;
  p.name = std::move(name);
  p.offset = total_;
  p.ndim = shape.ndim;
  p.shape = shape.shape;
  p.numel = shape.numel();
  total_ += (static_cast<size_t>(p.numel) + 15) / 16 * 16;
  infos_.push_back(std::move(p));
  return static_cast<Id>(infos_.size() - 1);
}

void ParamStore::finalize() {
  if (finalized_) return;
  params_ = FloatBuffer(total_);
  grads_ = FloatBuffer(total_);
  finalized_ = true;
}

const ParamInfo& ParamStore::info(Id id) const {
  if (id < 0 || static_cast<size_t>(id) >= infos_.size()) {
    throw std::out_of_range("ParamStore: no parameter id " + std::to_string(id));
  }
  return infos_[static_cast<size_t>(id)];
}

std::optional<ParamStore::Id> ParamStore::find(std::string_view name) const {
  for (size_t i = 0; i < infos_.size(); ++i) {
    if (infos_[i].name == name) return static_cast<Id>(i);
  }
  return std::nullopt;
}

ParamStore::Id ParamStore::at(std::string_view name) const {
  auto id = find(name);
  if (!id) throw std::out_of_range("ParamStore: no parameter named " + std::string(name));
  return *id;
}

namespace {
TensorView make_view(float* base, const ParamInfo& p) {
  TensorView v;
  v.data = base + p.offset;
  v.ndim = p.ndim;
  v.shape = p.shape;
  return v;
}
}  // namespace

TensorView ParamStore::value(Id id) {
  if (!finalized_) throw std::logic_error("ParamStore::value before finalize()");
  return make_view(params_.data(), info(id));
}

std::span<const float> ParamStore::values(Id id) const {
  if (!finalized_) throw std::logic_error("ParamStore::values before finalize()");
  const ParamInfo& p = info(id);
  return {params_.data() + p.offset, static_cast<size_t>(p.numel)};
}

TensorView ParamStore::grad(Id id) {
  if (info(id).frozen) return {};
  return grad_storage(id);
}

TensorView ParamStore::grad_storage(Id id) {
  if (!finalized_) throw std::logic_error("ParamStore::grad before finalize()");
  return make_view(grads_.data(), info(id));
}

void ParamStore::set_frozen(Id id, bool frozen) {
  info(id);
  infos_[static_cast<size_t>(id)].frozen = frozen;
}

size_t ParamStore::set_frozen_prefix(std::string_view prefix, bool frozen) {
  size_t n = 0;
  for (ParamInfo& p : infos_) {
    if (p.name.starts_with(prefix)) {
      p.frozen = frozen;
      ++n;
    }
  }
  return n;
}

void ParamStore::zero_grad() {
  if (finalized_) std::memset(grads_.data(), 0, total_ * sizeof(float));
}

int64_t ParamStore::num_parameters(bool trainable_only) const {
  int64_t n = 0;
  for (const ParamInfo& p : infos_) {
    if (!trainable_only || !p.frozen) n += p.numel;
  }
  return n;
}

}  // namespace vlmhrl::model
