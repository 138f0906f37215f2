#include "vlmhrl/agent/capacity.h"

namespace vlmhrl::agent {

CapacityExceeded::CapacityExceeded(std::string resource, std::uint64_t needed, std::uint64_t limit)
    : std::out_of_range("the history has " + std::to_string(needed) + " " + resource +
                        ", the model reads " + std::to_string(limit)),
      resource_(std::move(resource)),
      needed_(needed),
      limit_(limit) {}

void check_capacity(const model::FlamingoConfig& config, const TokenizedHistory& history) {
  const auto check = [](const char* resource, std::size_t needed, std::int64_t limit) {
    if (static_cast<std::int64_t>(needed) > limit)
      throw CapacityExceeded(resource, needed, static_cast<std::uint64_t>(limit));
  };
  check("tokens", history.ids.size(), config.lm.n_positions);
  check("images", history.media.size(), config.resampler.num_media_embeds);
}

}  // namespace vlmhrl::agent
