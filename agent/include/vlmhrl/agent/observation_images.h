// The policy's images of the simulator's symbolic observations (training and evaluation in
// the HRL loop): the 147 bytes themselves for a symbolic policy; for an RGB policy the
// agent's-eye view rendered with tiles of rgb_size / 7 pixels (env::render_observation: the
// agent drawn at the bottom centre, visible cells highlighted, unseen ones black), row-major
// rgb_size x rgb_size x 3. The skills keep reading the symbolic observations.
#pragma once

#include <cstdint>
#include <span>
#include <vector>

#include "vlmhrl/model/flamingo/config.h"

namespace vlmhrl::agent {

// One 147-byte symbolic view as a side x side RGB image (side a multiple of 7), row-major.
std::vector<uint8_t> render_view(std::span<const uint8_t> observation, int side);

class ObservationImages {
 public:
  explicit ObservationImages(const model::FlamingoConfig& config);
  int64_t image_bytes() const { return image_bytes_; }
  // Whether of() renders (an RGB policy); otherwise the observations are the images.
  bool renders() const { return rgb_; }
  // n * 147 bytes of observations -> n * image_bytes() bytes of images.
  std::vector<uint8_t> of(std::span<const uint8_t> observations) const;

 private:
  bool rgb_ = false;
  int tile_ = 0;
  int64_t image_bytes_ = 0;
};

}  // namespace vlmhrl::agent
