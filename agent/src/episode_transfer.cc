#include "vlmhrl/agent/episode_transfer.h"

#include <cstring>
#include <stdexcept>
#include <string>

namespace vlmhrl::agent {

namespace {

template <class T>
void put(std::vector<uint8_t>& out, const std::vector<T>& v) {
  const auto n = static_cast<uint64_t>(v.size());
  const auto* np = reinterpret_cast<const uint8_t*>(&n);
  out.insert(out.end(), np, np + sizeof(n));
  const auto* b = reinterpret_cast<const uint8_t*>(v.data());
  out.insert(out.end(), b, b + v.size() * sizeof(T));
}

template <class T>
std::vector<T> take(std::span<const uint8_t> bytes, size_t& at) {
  uint64_t n = 0;
  if (at + sizeof(n) > bytes.size()) throw std::runtime_error("episode bytes: truncated length");
  std::memcpy(&n, bytes.data() + at, sizeof(n));
  at += sizeof(n);
  if (n > (bytes.size() - at) / sizeof(T))
    throw std::runtime_error("episode bytes: " + std::to_string(n) + " entries past the end");
  std::vector<T> v(static_cast<size_t>(n));
  if (n > 0) std::memcpy(v.data(), bytes.data() + at, v.size() * sizeof(T));
  at += v.size() * sizeof(T);
  return v;
}

}  // namespace

void append_update_fields(const HrlEpisode& ep, std::vector<uint8_t>& out) {
  put(out, ep.history.ids);
  put(out, ep.history.media_locations);
  put(out, ep.history.decision_positions);
  put(out, std::vector<uint64_t>{ep.history.media.size()});
  put(out, ep.images);
  put(out, ep.actions);
  put(out, ep.logp_old);
  put(out, ep.value_old);
  put(out, ep.advantages);
  put(out, ep.returns);
}

HrlEpisode read_update_fields(std::span<const uint8_t> bytes, size_t& at) {
  HrlEpisode ep;
  ep.history.ids = take<int32_t>(bytes, at);
  ep.history.media_locations = take<uint8_t>(bytes, at);
  ep.history.decision_positions = take<int32_t>(bytes, at);
  const auto media = take<uint64_t>(bytes, at);
  ep.images = take<uint8_t>(bytes, at);
  ep.actions = take<int32_t>(bytes, at);
  ep.logp_old = take<float>(bytes, at);
  ep.value_old = take<float>(bytes, at);
  ep.advantages = take<float>(bytes, at);
  ep.returns = take<float>(bytes, at);
  const size_t K = ep.actions.size();
  if (media.size() != 1 || ep.history.media_locations.size() != ep.history.ids.size() ||
      ep.logp_old.size() != K || ep.value_old.size() != K || ep.advantages.size() != K ||
      ep.returns.size() != K || ep.history.decision_positions.size() < K)
    throw std::runtime_error("episode bytes: inconsistent field sizes");
  ep.history.media.resize(static_cast<size_t>(media[0]));
  ep.subgoals = ep.actions;
  return ep;
}

}  // namespace vlmhrl::agent
