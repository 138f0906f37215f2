#include "vlmhrl/agent/incremental_episode.h"

#include <cstring>
#include <stdexcept>
#include <string>
#include <utility>

#include "vlmhrl/agent/capacity.h"

namespace vlmhrl::agent {

int steps_of(const FinishedSubgoal& s, int64_t image_bytes) {
  return static_cast<int>(static_cast<int64_t>(s.observations.size()) / image_bytes);
}

void gather_images(const std::vector<MediaRef>& media, size_t begin, size_t end,
                   const uint8_t* initial_observation, std::span<const SubgoalView> subgoals,
                   std::vector<uint8_t>& out, int64_t image_bytes) {
  for (size_t m = begin; m < end; ++m) {
    const MediaRef& ref = media[m];
    const uint8_t* src = initial_observation;
    if (ref.subgoal >= 0) {
      const size_t k = static_cast<size_t>(ref.subgoal), step = static_cast<size_t>(ref.step);
      if (k >= subgoals.size() || step >= subgoals[k].observations.size())
        throw std::invalid_argument("gather_images: image " + std::to_string(ref.step) +
                                    " of subgoal " + std::to_string(ref.subgoal) +
                                    " is not among the history's observations");
      src = subgoals[k].observations[step];
    }
    out.insert(out.end(), src, src + image_bytes);
  }
}

FinishedSubgoal FinishedSubgoal::of(const SubgoalView& v, int64_t image_bytes) {
  FinishedSubgoal s;
  s.text = v.text;
  s.outcome = v.outcome;
  const auto n = static_cast<size_t>(image_bytes);
  s.observations.reserve(v.observations.size() * n);
  for (const uint8_t* o : v.observations) s.observations.insert(s.observations.end(), o, o + n);
  return s;
}

bool FinishedSubgoal::same_as(const SubgoalView& v, int64_t image_bytes) const {
  const auto n = static_cast<size_t>(image_bytes);
  if (text != v.text || outcome != v.outcome || observations.size() != v.observations.size() * n)
    return false;
  for (size_t k = 0; k < v.observations.size(); ++k)
    if (std::memcmp(observations.data() + k * n, v.observations[k], n) != 0) return false;
  return true;
}

SubgoalView FinishedSubgoal::view(int64_t image_bytes) const {
  const auto n = static_cast<size_t>(image_bytes);
  SubgoalView v{text, {}, outcome};
  for (size_t k = 0; k + n <= observations.size(); k += n)
    v.observations.push_back(observations.data() + k);
  return v;
}

EpisodeView EpisodeRecord::view(int64_t image_bytes) const {
  const auto bytes = static_cast<size_t>(image_bytes);
  if (initial_observation.size() != bytes)
    throw std::invalid_argument("episode: initial observation has " +
                                std::to_string(initial_observation.size()) + " bytes, expected " +
                                std::to_string(bytes));
  EpisodeView v{goal, initial_observation.data(), {}};
  for (size_t i = 0; i < subgoals.size(); ++i) {
    const size_t n = subgoals[i].observations.size();
    if (n % bytes != 0)
      throw std::invalid_argument("episode: subgoal " + std::to_string(i) + " has " +
                                  std::to_string(n) + " observation bytes, not a multiple of " +
                                  std::to_string(bytes));
    v.subgoals.push_back(subgoals[i].view(image_bytes));
  }
  return v;
}

IncrementalEpisode::IncrementalEpisode(const model::FlamingoPolicy& policy,
                                       const model::BpeTokenizer& tokenizer, HistoryMode mode,
                                       HistoryStyle style)
    : policy_(policy),
      image_bytes_(policy.config().image_bytes()),
      builder_(tokenizer, mode, style) {
  const model::FlamingoConfig& mc = policy_.config();
  state_ = policy_.make_state(mc.lm.n_positions, mc.resampler.num_media_embeds);
}

void IncrementalEpisode::start(std::string goal, const uint8_t* initial_observation) {
  state_.reset();
  builder_.start(goal);
  goal_ = std::move(goal);
  initial_.assign(initial_observation, initial_observation + image_bytes_);
  records_.clear();
  tokens_done_ = media_done_ = 0;
}

void IncrementalEpisode::add(FinishedSubgoal subgoal) {
  builder_.add_subgoal(subgoal.text, steps_of(subgoal, image_bytes_), subgoal.outcome);
  records_.push_back(std::move(subgoal));
}

Room IncrementalEpisode::room() const {
  const model::FlamingoConfig& mc = policy_.config();
  const TokenizedHistory& h = builder_.history();
  return {mc.lm.n_positions - static_cast<int64_t>(h.ids.size()),
          mc.resampler.num_media_embeds - static_cast<int64_t>(h.media.size())};
}

void IncrementalEpisode::refresh_views() {
  views_.clear();
  for (const FinishedSubgoal& s : records_) views_.push_back(s.view(image_bytes_));
}

model::FlamingoOutputs IncrementalEpisode::decide(std::span<const uint8_t> action_mask,
                                                  model::Arena& arena) {
  const TokenizedHistory& h = builder_.history();
  check_capacity(policy_.config(), h);
  refresh_views();
  new_images_.clear();
  gather_images(h.media, media_done_, h.media.size(), initial_.data(), views_, new_images_,
                image_bytes_);
  const model::FlamingoOutputs out = policy_.extend(
      state_, new_images_, std::span<const int32_t>(h.ids).subspan(tokens_done_),
      std::span<const uint8_t>(h.media_locations).subspan(tokens_done_), action_mask, arena);
  tokens_done_ = h.ids.size();
  media_done_ = h.media.size();
  return out;
}

void IncrementalEpisode::all_images(std::vector<uint8_t>& out) const {
  std::vector<SubgoalView> views;
  for (const FinishedSubgoal& s : records_) views.push_back(s.view(image_bytes_));
  out.clear();
  const TokenizedHistory& h = builder_.history();
  gather_images(h.media, 0, h.media.size(), initial_.data(), views, out, image_bytes_);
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
