#include "vlmhrl/server_app/observation_bytes.h"

#include <stdexcept>

namespace vlmhrl::server_app {

namespace {

bool reads_images(const agent::FlamingoConfig& c) {
  return c.vision.input == agent::VisionInput::kRgb;
}

}  // namespace

server::ObservationSpec observation_spec(const agent::FlamingoConfig& config) {
  if (!reads_images(config)) return {true, false, 0, 0};
  const auto side = static_cast<std::uint32_t>(config.vision.rgb_size);
  return {false, true, side, side};
}

const std::uint8_t* observation_bytes(const server::Observation& o,
                                      const agent::FlamingoConfig& config,
                                      const std::string& where) {
  if (!reads_images(config)) {
    if (o.kind != server::Observation::Kind::kSymbolic)
      throw std::invalid_argument(where +
                                  ": this task's policy reads BabyAI symbolic observations "
                                  "(SymbolicObservation, 147 bytes), not images (GetServerInfo "
                                  "lists what each task's policy reads)");
    return o.grid.data();
  }
  const int side = config.vision.rgb_size;
  const std::string wanted = std::to_string(side) + "x" + std::to_string(side);
  if (o.kind != server::Observation::Kind::kImage)
    throw std::invalid_argument(where + ": this task's policy reads " + wanted +
                                " RGB images (EncodedImage: PNG, JPEG or raw RGB), not symbolic "
                                "observations (GetServerInfo lists what each task's policy "
                                "reads)");
  if (o.image.width != side || o.image.height != side ||
      o.image.rgb.size() != static_cast<size_t>(side) * side * 3)
    throw std::invalid_argument(where + ": an image of " + std::to_string(o.image.width) + "x" +
                                std::to_string(o.image.height) + "; this task's policy reads " +
                                wanted + " RGB images (the server does not resize)");
  return o.image.rgb.data();
}

}  // namespace vlmhrl::server_app
