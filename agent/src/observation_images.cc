#include "vlmhrl/agent/observation_images.h"

#include <stdexcept>
#include <string>

#include "vlmhrl/agent/history.h"
#include "vlmhrl/env/render.h"

namespace vlmhrl::agent {

std::vector<uint8_t> render_view(std::span<const uint8_t> observation, int side) {
  if (observation.size() != static_cast<size_t>(kObservationBytes) || side < 7 || side % 7 != 0)
    throw std::invalid_argument("render_view: " + std::to_string(observation.size()) +
                                " bytes at side " + std::to_string(side) +
                                " (147 bytes, a positive multiple of 7)");
  return env::render_observation(observation, side / 7).rgb;
}

ObservationImages::ObservationImages(const model::FlamingoConfig& config)
    : rgb_(config.vision.input == model::VisionInput::kRgb),
      tile_(config.vision.rgb_size / 7),
      image_bytes_(config.image_bytes()) {
  if (rgb_ && (config.vision.rgb_size % 7 != 0 || tile_ < 1))
    throw std::invalid_argument("observation images: rgb_size " +
                                std::to_string(config.vision.rgb_size) +
                                " is not a positive multiple of 7");
}

std::vector<uint8_t> ObservationImages::of(std::span<const uint8_t> observations) const {
  if (observations.size() % kObservationBytes != 0)
    throw std::invalid_argument("observation images: " + std::to_string(observations.size()) +
                                " bytes are not whole 147-byte observations");
  if (!rgb_) return {observations.begin(), observations.end()};
  const size_t n = observations.size() / kObservationBytes;
  std::vector<uint8_t> out;
  out.reserve(n * static_cast<size_t>(image_bytes_));
  for (size_t i = 0; i < n; ++i) {
    const env::Image img = env::render_observation(
        observations.subspan(i * kObservationBytes, kObservationBytes), tile_);
    out.insert(out.end(), img.rgb.begin(), img.rgb.end());
  }
  return out;
}

}  // namespace vlmhrl::agent
