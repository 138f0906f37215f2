// The model's capacity (the tokens and images one history may hold) and the typed refusal
// of a history beyond it: an expected answer, not malformed input, so callers tell it from
// std::invalid_argument by its type and the server answers it OUT_OF_RANGE.
#pragma once

#include <cstdint>
#include <stdexcept>
#include <string>

#include "vlmhrl/agent/history.h"
#include "vlmhrl/model/flamingo/config.h"

namespace vlmhrl::agent {

class CapacityExceeded : public std::out_of_range {
 public:
  // resource: "tokens" or "images"; needed: what the history holds; limit: what the model reads.
  CapacityExceeded(std::string resource, std::uint64_t needed, std::uint64_t limit);
  const std::string& resource() const { return resource_; }
  std::uint64_t needed() const { return needed_; }
  std::uint64_t limit() const { return limit_; }

 private:
  std::string resource_;
  std::uint64_t needed_, limit_;
};

// Throws CapacityExceeded when the history holds more tokens or images than the model reads.
void check_capacity(const model::FlamingoConfig& config, const TokenizedHistory& history);

}  // namespace vlmhrl::agent
