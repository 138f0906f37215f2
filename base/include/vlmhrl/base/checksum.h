// FNV-1a over raw bytes: a cheap identity of a training state, compared across the processes
// of a data-parallel run (not a cryptographic digest).
#pragma once

#include <cstddef>
#include <cstdint>

namespace vlmhrl::base {

class Fnv1a {
 public:
  void add(const void* data, size_t bytes) {
    const auto* b = static_cast<const uint8_t*>(data);
    for (size_t i = 0; i < bytes; ++i) h_ = (h_ ^ b[i]) * 1099511628211ULL;
  }
  uint64_t value() const { return h_; }

 private:
  uint64_t h_ = 1469598103934665603ULL;
};

}  // namespace vlmhrl::base
