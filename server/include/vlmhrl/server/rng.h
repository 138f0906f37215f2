// Seeded, library-independent randomness and hashing (same result on any machine).
#pragma once

#include <cstdint>
#include <string_view>

#include "vlmhrl/base/random.h"

namespace vlmhrl::server {

using base::splitmix64;

// FNV-1a 64 over bytes, folded into `h` (start with kFnvOffset).
inline constexpr std::uint64_t kFnvOffset = 0xCBF29CE484222325ULL;
inline std::uint64_t fnv1a(std::string_view bytes, std::uint64_t h = kFnvOffset) {
  for (unsigned char c : bytes) {
    h ^= c;
    h *= 0x100000001B3ULL;
  }
  return h;
}

// Uniform integer in [0, n) without modulo bias (Lemire's method with rejection).
inline std::uint32_t uniform_below(std::uint64_t& state, std::uint32_t n) {
  const std::uint64_t threshold = (0x100000000ULL - n) % n;
  for (;;) {
    const std::uint64_t r = splitmix64(state) >> 32;
    const std::uint64_t m = r * n;
    if ((m & 0xFFFFFFFFULL) >= threshold) return static_cast<std::uint32_t>(m >> 32);
  }
}

}  // namespace vlmhrl::server
