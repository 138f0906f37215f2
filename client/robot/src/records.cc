#include "vlmhrl/robot/records.h"

#include <stdexcept>
#include <string>
#include <vector>

#include "vlmhrl/agent/env_api.h"
#include "vlmhrl/agent/observation_images.h"
#include "vlmhrl/base/image_codec.h"

namespace vlmhrl::robot {

v1::Observation symbolic_observation(const uint8_t* bytes, int direction) {
  v1::Observation o;
  o.mutable_symbolic()->set_grid(reinterpret_cast<const char*>(bytes), agent::kObservationBytes);
  o.set_direction(static_cast<std::uint32_t>(direction));
  return o;
}

ObservationFormat ObservationFormat::parse(const std::string& name, int side) {
  ObservationFormat f;
  f.side = side;
  if (name == "symbolic")
    f.kind = Kind::kSymbolic;
  else if (name == "png")
    f.kind = Kind::kPng;
  else if (name == "raw")
    f.kind = Kind::kRawRgb;
  else
    throw std::invalid_argument("--observations: unknown value \"" + name +
                                "\" (expected symbolic, png or raw)");
  if (f.kind != Kind::kSymbolic && (side < 7 || side % 7 != 0))
    throw std::invalid_argument("--image-size " + std::to_string(side) +
                                ": a positive multiple of 7 (the 7x7 view's tiles)");
  return f;
}

v1::Observation observation(const uint8_t* bytes, int direction, const ObservationFormat& format) {
  if (format.kind == ObservationFormat::Kind::kSymbolic)
    return symbolic_observation(bytes, direction);
  const std::vector<uint8_t> rgb =
      agent::render_view(std::span<const uint8_t>(bytes, agent::kObservationBytes), format.side);
  v1::Observation o;
  v1::EncodedImage* im = o.mutable_image();
  im->set_width(static_cast<std::uint32_t>(format.side));
  im->set_height(static_cast<std::uint32_t>(format.side));
  if (format.kind == ObservationFormat::Kind::kPng) {
    base::RgbPixels px;
    px.width = format.side;
    px.height = format.side;
    px.rgb = rgb;
    const std::vector<uint8_t> png = base::encode_png(px);
    im->set_data(reinterpret_cast<const char*>(png.data()), png.size());
    im->set_encoding(v1::IMAGE_ENCODING_PNG);
  } else {
    im->set_data(reinterpret_cast<const char*>(rgb.data()), rgb.size());
    im->set_encoding(v1::IMAGE_ENCODING_RAW_RGB);
  }
  o.set_direction(static_cast<std::uint32_t>(direction));
  return o;
}

v1::SubgoalStatus subgoal_status(agent::SubgoalOutcome outcome) {
  switch (outcome) {
    case agent::SubgoalOutcome::kSuccess:
      return v1::SUBGOAL_STATUS_SUCCESS;
    case agent::SubgoalOutcome::kFailure:
      return v1::SUBGOAL_STATUS_FAILURE;
    case agent::SubgoalOutcome::kInProgress:
      break;
  }
  return v1::SUBGOAL_STATUS_IN_PROGRESS;
}

v1::SubgoalRecord subgoal_record(std::uint32_t seq, const agent::Subgoal& subgoal,
                                 const agent::SubgoalRun& run, int start_step, int end_step,
                                 int direction, const ObservationFormat& format) {
  v1::SubgoalRecord r;
  r.set_subgoal_seq(seq);
  r.set_subgoal_id(static_cast<std::uint32_t>(subgoal.id));
  r.set_subgoal_text(run.text);
  r.set_skill(std::string(agent::skill_name(subgoal.skill)));
  r.set_start_step(static_cast<std::uint32_t>(start_step));
  r.set_end_step(static_cast<std::uint32_t>(end_step));
  for (int k = 0; k < run.steps; ++k) {
    *r.add_observations() =
        observation(&run.observations[static_cast<std::size_t>(k) * agent::kObservationBytes],
                    direction, format);
  }
  r.set_status(subgoal_status(run.outcome));
  r.set_reward(run.last_reward);
  return r;
}

}  // namespace vlmhrl::robot
