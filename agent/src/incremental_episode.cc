#include "vlmhrl/agent/incremental_episode.h"

#include <stdexcept>
#include <string>
#include <utility>

#include "vlmhrl/agent/capacity.h"

namespace vlmhrl::agent {

int steps_of(const FinishedSubgoal& s) {
  return static_cast<int>(s.observations.size() / kObservationBytes);
}

void gather_images(const std::vector<MediaRef>& media, size_t begin, size_t end,
                   const uint8_t* initial_observation,
                   const std::vector<const uint8_t*>& subgoal_observations,
                   std::vector<uint8_t>& out) {
  for (size_t m = begin; m < end; ++m) {
    const MediaRef& ref = media[m];
    const uint8_t* src = nullptr;
    if (ref.subgoal < 0) {
      src = initial_observation;
    } else {
      if (static_cast<size_t>(ref.subgoal) >= subgoal_observations.size())
        throw std::invalid_argument(
            "gather_images: image of subgoal " + std::to_string(ref.subgoal) + " but only " +
            std::to_string(subgoal_observations.size()) + " subgoals have observations");
      src = subgoal_observations[static_cast<size_t>(ref.subgoal)] +
            static_cast<size_t>(ref.step) * kObservationBytes;
    }
    out.insert(out.end(), src, src + kObservationBytes);
  }
}

IncrementalEpisode::IncrementalEpisode(const model::FlamingoPolicy& policy,
                                       const model::BpeTokenizer& tokenizer, HistoryMode mode,
                                       HistoryStyle style)
    : policy_(policy), builder_(tokenizer, mode, style) {
  const model::FlamingoConfig& mc = policy_.config();
  state_ = policy_.make_state(mc.lm.n_positions, mc.resampler.num_media_embeds);
}

void IncrementalEpisode::start(std::string goal, std::vector<uint8_t> initial_observation) {
  state_.reset();
  builder_.start(goal);
  goal_ = std::move(goal);
  initial_ = std::move(initial_observation);
  records_.clear();
  tokens_done_ = media_done_ = 0;
}

void IncrementalEpisode::add(FinishedSubgoal subgoal) {
  builder_.add_subgoal(subgoal.text, steps_of(subgoal), subgoal.outcome);
  records_.push_back(std::move(subgoal));
}

Room IncrementalEpisode::room() const {
  const model::FlamingoConfig& mc = policy_.config();
  const TokenizedHistory& h = builder_.history();
  return {mc.lm.n_positions - static_cast<int64_t>(h.ids.size()),
          mc.resampler.num_media_embeds - static_cast<int64_t>(h.media.size())};
}

void IncrementalEpisode::observation_pointers() {
  observations_.clear();
  for (const FinishedSubgoal& s : records_) observations_.push_back(s.observations.data());
}

model::FlamingoOutputs IncrementalEpisode::decide(std::span<const uint8_t> action_mask,
                                                  model::Arena& arena) {
  const TokenizedHistory& h = builder_.history();
  check_capacity(policy_.config(), h);
  observation_pointers();
  new_images_.clear();
  gather_images(h.media, media_done_, h.media.size(), initial_.data(), observations_, new_images_);
  const model::FlamingoOutputs out = policy_.extend(
      state_, new_images_, std::span<const int32_t>(h.ids).subspan(tokens_done_),
      std::span<const uint8_t>(h.media_locations).subspan(tokens_done_), action_mask, arena);
  tokens_done_ = h.ids.size();
  media_done_ = h.media.size();
  return out;
}

void IncrementalEpisode::all_images(std::vector<uint8_t>& out) const {
  std::vector<const uint8_t*> ptrs;
  for (const FinishedSubgoal& s : records_) ptrs.push_back(s.observations.data());
  out.clear();
  const TokenizedHistory& h = builder_.history();
  gather_images(h.media, 0, h.media.size(), initial_.data(), ptrs, out);
}

size_t IncrementalEpisode::bytes() const {
  size_t n = state_.bytes() + goal_.size() + initial_.size();
  for (const FinishedSubgoal& s : records_) n += s.text.size() + s.observations.size();
  const TokenizedHistory& h = builder_.history();
  n += h.ids.size() * sizeof(int32_t) + h.media_locations.size() +
       h.media.size() * sizeof(h.media[0]);
  return n;
}

}  // namespace vlmhrl::agent
