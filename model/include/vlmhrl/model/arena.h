// Arenas: one big 64-byte-aligned float buffer handed out by a bump pointer. Activations,
// gradients of activations and scratch live in arenas so a training step performs no heap
// allocation after its first (warm-up) pass, and pages are touched once.
#pragma once

#include <cstddef>
#include <cstdint>
#include <initializer_list>
#include <memory>
#include <vector>

#include "vlmhrl/model/tensor.h"

namespace vlmhrl::model {

// Owning, zero-initialised, 64-byte-aligned float buffer (pages are touched on allocation).
class FloatBuffer {
 public:
  FloatBuffer() = default;
  explicit FloatBuffer(size_t n);
  FloatBuffer(FloatBuffer&&) noexcept = default;
  FloatBuffer& operator=(FloatBuffer&&) noexcept = default;
  float* data() { return data_.get(); }
  const float* data() const { return data_.get(); }
  size_t size() const { return size_; }
  void fill(float v);
  // Makes room for at least `needed` floats, keeping the first `keep` (the rest of a grown
  // buffer is zero). Capacity grows by half again at least, so a buffer appended to step by
  // step (an episode's key/value cache) is copied O(log n) times.
  void reserve(size_t needed, size_t keep);

 private:
  struct Free {
    void operator()(float* p) const;
  };
  std::unique_ptr<float[], Free> data_;
  size_t size_ = 0;
};

// Bump allocator. alloc() never invalidates earlier views. When a request does not fit, a new
// chunk is added (a warm-up cost); reset() rewinds and, if several chunks were used, merges them
// into one chunk of the total size, so the next identical pass allocates nothing.
class Arena {
 public:
  explicit Arena(size_t initial_floats = 0);
  // A view of the given shape, 16-float (64-byte) aligned. Contents are unspecified unless
  // zeroed (alloc_zero, or zero_all() after reset()).
  TensorView alloc(std::initializer_list<int64_t> dims);
  TensorView alloc_zero(std::initializer_list<int64_t> dims);
  float* alloc_floats(size_t n);
  void reset();
  // Sets everything handed out since the last reset() to 0 (one memset per chunk).
  void zero_used();
  size_t used_floats() const;
  size_t capacity_floats() const;
  // Number of chunk allocations so far: constant after warm-up (used by tests).
  size_t chunk_allocations() const { return chunk_allocations_; }

 private:
  struct Chunk {
    FloatBuffer buf;
    size_t used = 0;
  };
  std::vector<Chunk> chunks_;
  size_t current_ = 0;
  size_t chunk_allocations_ = 0;
};

}  // namespace vlmhrl::model
