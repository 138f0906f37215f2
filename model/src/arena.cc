#include "vlmhrl/model/arena.h"

#include <algorithm>
#include <cstdlib>
#include <cstring>
#include <new>
#include <stdexcept>

#if defined(__linux__)
#include <sys/mman.h>
#endif

namespace vlmhrl::model {

namespace {
constexpr size_t kAlignFloats = 16;  // 64 bytes
constexpr size_t kHugePage = size_t{2} << 20;
size_t round_up(size_t n) {
  return (n + kAlignFloats - 1) / kAlignFloats * kAlignFloats;
}
}  // namespace

void FloatBuffer::Free::operator()(float* p) const {
  std::free(p);
}

FloatBuffer::FloatBuffer(size_t n) : size_(n) {
  if (n == 0) return;
  const size_t bytes = round_up(n) * sizeof(float);
  // Buffers of 2 MiB or more (arenas, parameters, gradients, optimizer moments) are aligned to
  // 2 MiB and asked for transparent huge pages (the kernel's default here is "madvise"): a
  // training step streams GiBs through them, and packing a GEMM operand touches one page per
  // row, so with 4 KiB pages TLB misses and page faults cost several percent of a PPO step.
  const bool huge = bytes >= kHugePage;
  const size_t size = huge ? (bytes + kHugePage - 1) / kHugePage * kHugePage : bytes;
  void* p = std::aligned_alloc(huge ? kHugePage : 64, size);
  if (p == nullptr) throw std::bad_alloc();
#if defined(__linux__) && defined(MADV_HUGEPAGE)
  if (huge) madvise(p, size, MADV_HUGEPAGE);  // advice only: if refused, 4 KiB pages
#endif
  std::memset(p, 0, bytes);  // touch every page once, here
  data_.reset(static_cast<float*>(p));
}

void FloatBuffer::fill(float v) {
  for (size_t i = 0; i < size_; ++i) data_[i] = v;
}

void FloatBuffer::reserve(size_t needed, size_t keep) {
  if (needed <= size_) return;
  FloatBuffer grown(std::max(needed, size_ + size_ / 2));
  if (keep > 0) std::memcpy(grown.data(), data(), std::min(keep, size_) * sizeof(float));
  *this = std::move(grown);
}

Arena::Arena(size_t initial_floats) {
  if (initial_floats > 0) {
    chunks_.push_back({FloatBuffer(round_up(initial_floats)), 0});
    ++chunk_allocations_;
  }
}

float* Arena::alloc_floats(size_t n) {
  const size_t need = round_up(n == 0 ? 1 : n);
  while (current_ < chunks_.size()) {
    Chunk& c = chunks_[current_];
    if (c.buf.size() - c.used >= need) {
      float* p = c.buf.data() + c.used;
      c.used += need;
      return p;
    }
    ++current_;
  }
  size_t total = 0;
  for (const Chunk& c : chunks_) total += c.buf.size();
  const size_t size = round_up(std::max(need, total));  // at least double the capacity
  chunks_.push_back({FloatBuffer(size), need});
  ++chunk_allocations_;
  current_ = chunks_.size() - 1;
  return chunks_.back().buf.data();
}

TensorView Arena::alloc(std::initializer_list<int64_t> dims) {
  TensorView v(nullptr, dims);
  v.data = alloc_floats(static_cast<size_t>(v.numel()));
  return v;
}

TensorView Arena::alloc_zero(std::initializer_list<int64_t> dims) {
  TensorView v = alloc(dims);
  std::memset(v.data, 0, static_cast<size_t>(v.numel()) * sizeof(float));
  return v;
}

void Arena::reset() {
  if (chunks_.size() > 1) {
    size_t total = 0;
    for (const Chunk& c : chunks_) total += c.buf.size();
    chunks_.clear();
    chunks_.push_back({FloatBuffer(total), 0});
    ++chunk_allocations_;
  }
  for (Chunk& c : chunks_) c.used = 0;
  current_ = 0;
}

void Arena::zero_used() {
  for (Chunk& c : chunks_) std::memset(c.buf.data(), 0, c.used * sizeof(float));
}

size_t Arena::used_floats() const {
  size_t n = 0;
  for (const Chunk& c : chunks_) n += c.used;
  return n;
}

size_t Arena::capacity_floats() const {
  size_t n = 0;
  for (const Chunk& c : chunks_) n += c.buf.size();
  return n;
}

}  // namespace vlmhrl::model
