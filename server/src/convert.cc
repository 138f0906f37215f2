// All request validation and proto <-> struct translation of the server.
#include "vlmhrl/server/convert.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <set>

#include <google/protobuf/unknown_field_set.h>

#include "vlmhrl/base/image_codec.h"
#include "vlmhrl/server/rng.h"

namespace vlmhrl::server {

void throw_invalid(const std::string& message) {
  throw RpcError(grpc::StatusCode::INVALID_ARGUMENT, message);
}
void throw_not_found(const std::string& message) {
  throw RpcError(grpc::StatusCode::NOT_FOUND, message);
}
void throw_precondition(const std::string& message) {
  throw RpcError(grpc::StatusCode::FAILED_PRECONDITION, message);
}

ValidationLimits ValidationLimits::from(const ServerConfig& c) {
  ValidationLimits l;
  l.max_history_subgoals = c.max_history_subgoals;
  l.max_observations = c.max_observations;
  l.max_text_bytes = c.max_text_bytes;
  l.max_image_bytes = c.max_image_bytes;
  l.max_image_side = c.max_image_side;
  return l;
}

namespace {

void validate_text(const std::string& field, const std::string& value, const ValidationLimits& l,
                   bool required) {
  if (required && value.empty()) throw_invalid(field + ": must not be empty");
  if (value.size() > l.max_text_bytes) {
    throw_invalid(field + ": " + std::to_string(value.size()) + " bytes exceeds the limit of " +
                  std::to_string(l.max_text_bytes));
  }
}

void require_finite(const std::string& field, double v) {
  if (!std::isfinite(v)) throw_invalid(field + ": must be a finite number");
}

std::string index(const std::string& field, std::size_t i) {
  return field + "[" + std::to_string(i) + "]";
}

bool starts_with(const std::string& data, const char* magic, std::size_t n) {
  return data.size() >= n && data.compare(0, n, magic, n) == 0;
}

RgbImage decode_image(const std::string& field, const v1::EncodedImage& img,
                      const ValidationLimits& l) {
  const std::string& data = img.data();
  if (data.size() > l.max_image_bytes) {
    throw_invalid(field + ".data: " + std::to_string(data.size()) + " bytes exceeds the limit of " +
                  std::to_string(l.max_image_bytes));
  }
  const std::string size_words = std::to_string(img.width()) + "x" + std::to_string(img.height());
  RgbImage out;
  switch (img.encoding()) {
    case v1::IMAGE_ENCODING_RAW_RGB: {
      if (img.width() == 0 || img.height() == 0) {
        throw_invalid(field + ": RAW_RGB needs width and height (got " + size_words + ")");
      }
      if (img.width() > l.max_image_side || img.height() > l.max_image_side) {
        throw_invalid(field + ": image " + size_words + " exceeds the side limit of " +
                      std::to_string(l.max_image_side));
      }
      const std::uint64_t expected = std::uint64_t{img.width()} * img.height() * 3;
      if (data.size() != expected) {
        throw_invalid(field + ".data: " + std::to_string(data.size()) + " bytes, but a RAW_RGB " +
                      "image of " + size_words + " is " + std::to_string(expected) +
                      " (width x height x 3, R G B per pixel)");
      }
      out.width = static_cast<int>(img.width());
      out.height = static_cast<int>(img.height());
      out.rgb.assign(data.begin(), data.end());
      return out;
    }
    case v1::IMAGE_ENCODING_PNG:
      if (!starts_with(data, "\x89PNG\r\n\x1a\n", 8)) {
        throw_invalid(field + ".data: encoding is PNG but the bytes are not a PNG file");
      }
      break;
    case v1::IMAGE_ENCODING_JPEG:
      if (!starts_with(data, "\xFF\xD8\xFF", 3)) {
        throw_invalid(field + ".data: encoding is JPEG but the bytes are not a JPEG file");
      }
      break;
    case v1::IMAGE_ENCODING_UNSPECIFIED:
      throw_invalid(field + ".encoding: must be set (PNG, JPEG or RAW_RGB)");
    default:
      throw_invalid(field + ".encoding: unknown value " + std::to_string(img.encoding()) +
                    " (PNG, JPEG or RAW_RGB)");
  }
  try {
    const auto* bytes = reinterpret_cast<const std::uint8_t*>(data.data());
    base::RgbPixels pixels =
        base::decode_image({bytes, data.size()},
                           img.encoding() == v1::IMAGE_ENCODING_PNG ? base::ImageFormat::kPng
                                                                    : base::ImageFormat::kJpeg,
                           l.max_image_side);
    out.width = pixels.width;
    out.height = pixels.height;
    out.rgb = std::move(pixels.rgb);
  } catch (const base::ImageDecodeError& e) {
    throw_invalid(field + ".data: " + e.what());
  }
  if ((img.width() != 0 && img.width() != static_cast<std::uint32_t>(out.width)) ||
      (img.height() != 0 && img.height() != static_cast<std::uint32_t>(out.height))) {
    throw_invalid(field + ": width x height says " + size_words + " but the image decodes to " +
                  std::to_string(out.width) + "x" + std::to_string(out.height));
  }
  return out;
}

SubgoalStatus status_from_proto(const std::string& field, int status) {
  switch (status) {
    case v1::SUBGOAL_STATUS_IN_PROGRESS:
      return SubgoalStatus::kInProgress;
    case v1::SUBGOAL_STATUS_SUCCESS:
      return SubgoalStatus::kSuccess;
    case v1::SUBGOAL_STATUS_FAILURE:
      return SubgoalStatus::kFailure;
    case v1::SUBGOAL_STATUS_UNSPECIFIED:
      throw_invalid(field + ": must be set (IN_PROGRESS, SUCCESS or FAILURE)");
    default:
      throw_invalid(field + ": unknown value " + std::to_string(status));
  }
}

}  // namespace

void validate_id(const std::string& field, const std::string& value) {
  if (value.empty()) throw_invalid(field + ": must not be empty");
  if (value.size() > 128) {
    throw_invalid(field + ": " + std::to_string(value.size()) + " characters exceeds 128");
  }
  for (unsigned char c : value) {
    if (c < 0x21 || c > 0x7E) {
      throw_invalid(field + ": only printable ASCII characters (no spaces) are allowed");
    }
  }
}

namespace {

// "A, B, C": the registered task names, for errors that name what a client may ask for.
std::string task_names(const TaskRegistry& registry) {
  std::string names;
  for (const auto& t : registry.tasks()) names += (names.empty() ? "" : ", ") + t->name;
  return names;
}

}  // namespace

std::shared_ptr<const TaskSpec> resolve_task(const std::string& field, const v1::Task& task,
                                             const TaskRegistry& registry,
                                             const ValidationLimits& limits) {
  switch (task.kind_case()) {
    case v1::Task::kName: {
      if (task.name().empty()) throw_invalid(field + ".name: must not be empty");
      auto found = registry.find(task.name());
      if (!found) {
        throw_not_found(field + ".name: unknown task \"" + task.name() +
                        "\" (tasks: " + task_names(registry) + ")");
      }
      return found;
    }
    case v1::Task::kCustom: {
      const auto& list = task.custom().subgoals();
      if (list.empty()) throw_invalid(field + ".custom.subgoals: must not be empty");
      if (static_cast<std::uint32_t>(list.size()) > limits.max_custom_subgoals) {
        throw_invalid(field + ".custom.subgoals: " + std::to_string(list.size()) +
                      " entries exceeds the limit of " +
                      std::to_string(limits.max_custom_subgoals));
      }
      auto spec = std::make_shared<TaskSpec>();
      std::set<std::string> seen;
      for (int i = 0; i < list.size(); ++i) {
        const std::string at = index(field + ".custom.subgoals", static_cast<std::size_t>(i));
        auto skill = registry.skill_of(list[i]);
        if (!skill) throw_invalid(at + ": \"" + list[i] + "\" is not in the server's vocabulary");
        if (!seen.insert(list[i]).second) throw_invalid(at + ": \"" + list[i] + "\" repeats");
        spec->subgoals.push_back({list[i], *skill});
      }
      return spec;
    }
    case v1::Task::KIND_NOT_SET:
      break;
  }
  throw_invalid(field + ": must be set (name or custom)");
}

Observation observation_from_proto(const std::string& field, const v1::Observation& obs,
                                   const ValidationLimits& limits) {
  Observation out;
  if (obs.direction() > 3) {
    throw_invalid(field + ".direction: " + std::to_string(obs.direction()) + " is not in [0, 3]");
  }
  out.direction = static_cast<std::uint8_t>(obs.direction());
  switch (obs.kind_case()) {
    case v1::Observation::kSymbolic: {
      const std::string& g = obs.symbolic().grid();
      if (g.size() != kSymbolicBytes) {
        throw_invalid(field + ".symbolic.grid: expected " + std::to_string(kSymbolicBytes) +
                      " bytes, got " + std::to_string(g.size()));
      }
      static constexpr std::uint8_t kMax[3] = {kMaxObjectType, kMaxColour, kMaxState};
      static constexpr const char* kChannel[3] = {"type", "colour", "state"};
      for (std::size_t i = 0; i < kSymbolicBytes; ++i) {
        const auto v = static_cast<std::uint8_t>(g[i]);
        if (v > kMax[i % 3]) {
          const std::size_t cell = i / 3;
          throw_invalid(field + ".symbolic.grid: byte " + std::to_string(i) + " (x " +
                        std::to_string(cell / 7) + ", y " + std::to_string(cell % 7) + ", " +
                        kChannel[i % 3] + ") is " + std::to_string(v) + ", above " +
                        std::to_string(kMax[i % 3]));
        }
        out.grid[i] = v;
      }
      out.kind = Observation::Kind::kSymbolic;
      return out;
    }
    case v1::Observation::kImage:
      out.kind = Observation::Kind::kImage;
      out.image = decode_image(field + ".image", obs.image(), limits);
      return out;
    case v1::Observation::KIND_NOT_SET:
      break;
  }
  throw_invalid(field + ": must be set (symbolic or image)");
}

SubgoalRecord record_from_proto(const std::string& field, const v1::SubgoalRecord& r,
                                const TaskSpec& task, std::uint32_t expected_seq,
                                const ValidationLimits& limits) {
  if (r.subgoal_seq() != expected_seq) {
    throw_invalid(field + ".subgoal_seq: " + std::to_string(r.subgoal_seq()) + ", expected " +
                  std::to_string(expected_seq));
  }
  if (r.subgoal_id() >= task.subgoals.size()) {
    throw_invalid(field + ".subgoal_id: " + std::to_string(r.subgoal_id()) +
                  " is not in the task's subgoal set of " + std::to_string(task.subgoals.size()));
  }
  const SubgoalSpec& spec = task.subgoals[r.subgoal_id()];
  validate_text(field + ".subgoal_text", r.subgoal_text(), limits, true);
  if (r.skill() != spec.skill) {
    throw_invalid(field + ".skill: \"" + r.skill() + "\" but subgoal " +
                  std::to_string(r.subgoal_id()) + " (\"" + spec.text + "\") is served by " +
                  spec.skill);
  }
  if (r.end_step() < r.start_step()) {
    throw_invalid(field + ".end_step: " + std::to_string(r.end_step()) + " is before start_step " +
                  std::to_string(r.start_step()));
  }
  require_finite(field + ".reward", r.reward());
  require_finite(field + ".log_prob", r.log_prob());
  require_finite(field + ".value", r.value());
  if (r.log_prob() > 0.0F) throw_invalid(field + ".log_prob: must not be positive");
  SubgoalRecord out;
  out.subgoal_seq = r.subgoal_seq();
  out.subgoal_id = r.subgoal_id();
  out.subgoal_text = r.subgoal_text();
  out.skill = r.skill();
  out.start_step = r.start_step();
  out.end_step = r.end_step();
  out.status = status_from_proto(field + ".status", r.status());
  out.reward = r.reward();
  out.policy_version = r.policy_version();
  out.log_prob = r.log_prob();
  out.value = r.value();
  if (static_cast<std::uint32_t>(r.observations_size()) > limits.max_observations) {
    throw_invalid(field + ".observations: " + std::to_string(r.observations_size()) +
                  " exceeds the limit of " + std::to_string(limits.max_observations));
  }
  out.observations.reserve(static_cast<std::size_t>(r.observations_size()));
  for (int i = 0; i < r.observations_size(); ++i) {
    out.observations.push_back(observation_from_proto(
        index(field + ".observations", static_cast<std::size_t>(i)), r.observations(i), limits));
  }
  return out;
}

HistoryMode history_mode_from_proto(const std::string& field, int mode, HistoryMode fallback) {
  switch (mode) {
    case v1::HISTORY_MODE_UNSPECIFIED:
      return fallback;
    case v1::HISTORY_MODE_FULL:
      return HistoryMode::kFull;
    case v1::HISTORY_MODE_ABSTRACT:
      return HistoryMode::kAbstract;
    default:
      throw_invalid(field + ": unknown value " + std::to_string(mode));
  }
}

v1::HistoryMode history_mode_to_proto(HistoryMode mode) {
  return mode == HistoryMode::kFull ? v1::HISTORY_MODE_FULL : v1::HISTORY_MODE_ABSTRACT;
}

HistoryMode task_history_mode(const std::string& field, int mode, const TaskSpec& task,
                              HistoryMode fallback) {
  if (!task.history_mode) return history_mode_from_proto(field, mode, fallback);
  const HistoryMode declared = *task.history_mode;
  const HistoryMode asked = history_mode_from_proto(field, mode, declared);
  if (asked != declared) {
    const auto name = [](HistoryMode m) { return m == HistoryMode::kFull ? "FULL" : "ABSTRACT"; };
    throw_invalid(field + ": task " + task.name + " is declared with history mode " +
                  name(declared) + " (its policy reads that), not " + name(asked));
  }
  return declared;
}

void check_goal(const std::string& field, const std::string& goal, const TaskSpec& task) {
  if (task.goals.empty() ||
      std::find(task.goals.begin(), task.goals.end(), goal) != task.goals.end()) {
    return;
  }
  std::string goals;
  for (const std::string& g : task.goals) goals += (goals.empty() ? "\"" : ", \"") + g + "\"";
  throw_invalid(field + ": \"" + goal + "\" is not a goal of task " + task.name +
                " (its goals: " + goals + ")");
}

std::uint64_t derive_seed(const std::string& run_id, const std::string& episode_id,
                          std::uint32_t subgoal_seq) {
  std::uint64_t h = fnv1a(run_id);
  h = fnv1a(std::string_view("\0", 1), h);
  h = fnv1a(episode_id, h);
  std::uint64_t state = h ^ (static_cast<std::uint64_t>(subgoal_seq) << 32 | subgoal_seq);
  const std::uint64_t seed = splitmix64(state);
  return seed == 0 ? 1 : seed;
}

ProposalQuery proposal_query_from_proto(const v1::ProposeSubgoalRequest& req,
                                        const TaskRegistry& registry,
                                        const ValidationLimits& limits, HistoryMode default_mode) {
  validate_id("episode_id", req.episode_id());
  validate_id("run_id", req.run_id());
  if (!req.has_task()) throw_invalid("task: must be set (name or custom)");
  ProposalQuery q;
  q.task = resolve_task("task", req.task(), registry, limits);
  q.history_mode = task_history_mode("history_mode", req.history_mode(), *q.task, default_mode);
  if (!req.has_history()) throw_invalid("history: must be set");
  const v1::History& h = req.history();
  if (static_cast<std::uint32_t>(h.subgoals_size()) > limits.max_history_subgoals) {
    throw_invalid("history.subgoals: " + std::to_string(h.subgoals_size()) +
                  " subgoals exceeds the limit of " + std::to_string(limits.max_history_subgoals));
  }
  if (req.subgoal_seq() != static_cast<std::uint32_t>(h.subgoals_size())) {
    throw_invalid("subgoal_seq: " + std::to_string(req.subgoal_seq()) + " but history holds " +
                  std::to_string(h.subgoals_size()) + " subgoals");
  }
  validate_text("history.goal", h.goal(), limits, true);
  check_goal("history.goal", h.goal(), *q.task);
  if (!h.has_initial_observation()) throw_invalid("history.initial_observation: must be set");
  std::size_t total_obs = 1;
  for (const auto& r : h.subgoals()) total_obs += static_cast<std::size_t>(r.observations_size());
  if (total_obs > limits.max_observations) {
    throw_invalid("history: " + std::to_string(total_obs) + " observations exceeds the limit of " +
                  std::to_string(limits.max_observations));
  }
  q.history.goal = h.goal();
  q.history.initial_observation =
      observation_from_proto("history.initial_observation", h.initial_observation(), limits);
  q.history.subgoals.reserve(static_cast<std::size_t>(h.subgoals_size()));
  for (int i = 0; i < h.subgoals_size(); ++i) {
    q.history.subgoals.push_back(
        record_from_proto(index("history.subgoals", static_cast<std::size_t>(i)), h.subgoals(i),
                          *q.task, static_cast<std::uint32_t>(i), limits));
  }
  q.greedy = req.greedy();
  q.seed =
      req.seed() != 0 ? req.seed() : derive_seed(req.run_id(), req.episode_id(), req.subgoal_seq());
  q.episode_key = req.run_id() + "/" + req.episode_id();
  return q;
}

void proposal_to_proto(const ProposalQuery& q, const Proposal& p, std::uint32_t subgoal_seq,
                       v1::ProposeSubgoalResponse* resp) {
  const std::size_t n = q.task->subgoals.size();
  auto broken = [](const std::string& what) {
    throw RpcError(grpc::StatusCode::INTERNAL, "policy broke its contract: " + what);
  };
  if (p.subgoal_id >= n) broken("subgoal_id " + std::to_string(p.subgoal_id) + " out of range");
  if (p.probs.size() != n) broken("probs has " + std::to_string(p.probs.size()) + " entries");
  if (!std::isfinite(p.value) || !std::isfinite(p.log_prob)) broken("non-finite value/log_prob");
  for (float pr : p.probs) {
    if (!std::isfinite(pr) || pr < 0.0F) broken("invalid probability");
  }
  const SubgoalSpec& spec = q.task->subgoals[p.subgoal_id];
  resp->set_subgoal_id(p.subgoal_id);
  resp->set_subgoal_text(p.text.empty() ? spec.text : p.text);
  resp->set_skill(p.skill.empty() ? spec.skill : p.skill);
  resp->set_value(p.value);
  resp->set_log_prob(p.log_prob);
  resp->mutable_probs()->Assign(p.probs.begin(), p.probs.end());
  resp->set_policy_version(p.policy_version);
  resp->set_subgoal_seq(subgoal_seq);
  resp->set_cache_hit(p.cache_hit);
}

ValidatedReport validate_report(const v1::ReportSubgoalResultRequest& req,
                                std::shared_ptr<const TaskSpec> episode_task,
                                const TaskRegistry& registry, const ValidationLimits& limits,
                                HistoryMode default_mode) {
  validate_id("episode_id", req.episode_id());
  validate_id("run_id", req.run_id());
  if (!req.has_record()) throw_invalid("record: must be set");
  require_finite("episode_return", req.episode_return());
  ValidatedReport out;
  const std::uint32_t seq = req.record().subgoal_seq();
  if (seq == 0) {
    if (!req.has_start()) throw_invalid("start: required when record.subgoal_seq is 0");
    const v1::EpisodeStart& s = req.start();
    if (!s.has_task()) throw_invalid("start.task: must be set (name or custom)");
    out.task = resolve_task("start.task", s.task(), registry, limits);
    validate_text("start.goal", s.goal(), limits, true);
    check_goal("start.goal", s.goal(), *out.task);
    if (!s.has_initial_observation()) throw_invalid("start.initial_observation: must be set");
    observation_from_proto("start.initial_observation", s.initial_observation(), limits);
    out.history_mode =
        task_history_mode("start.history_mode", s.history_mode(), *out.task, default_mode);
  } else {
    if (!episode_task) throw_not_found("episode_id: unknown episode");
    out.task = std::move(episode_task);
  }
  out.record = record_from_proto("record", req.record(), *out.task, seq, limits);
  return out;
}

namespace {
TrainTarget target_from_proto(int t) {
  switch (t) {
    case v1::TRAIN_TARGET_HIGH_LEVEL:
      return TrainTarget::kHighLevel;
    case v1::TRAIN_TARGET_SKILL:
      return TrainTarget::kSkill;
    case v1::TRAIN_TARGET_BASELINE:
      return TrainTarget::kBaseline;
    case v1::TRAIN_TARGET_UNSPECIFIED:
      throw_invalid("target: must be set (HIGH_LEVEL, SKILL or BASELINE)");
    default:
      throw_invalid("target: unknown value " + std::to_string(t));
  }
}
}  // namespace

TrainConfig train_config_from_proto(v1::TrainRequest& r, const TaskRegistry& registry,
                                    HistoryMode default_mode) {
  // A job costs hours: a field this server does not know (a newer client, or mangled bytes)
  // is refused rather than silently dropped.
  const google::protobuf::UnknownFieldSet& unknown = r.GetReflection()->GetUnknownFields(r);
  if (unknown.field_count() > 0) {
    throw_invalid("request: field number " + std::to_string(unknown.field(0).number()) +
                  " is not a TrainRequest field of this server");
  }
  TrainConfig c;
  c.target = target_from_proto(r.target());
  if (c.target == TrainTarget::kSkill) {
    if (!r.level().empty())
      throw_invalid("level: must be empty for SKILL (its basic level is used)");
    if (r.skill().empty()) throw_invalid("skill: required for SKILL");
    if (!registry.has_skill(r.skill())) {
      std::set<std::string> skills;
      for (const auto& t : registry.tasks())
        for (const auto& sg : t->subgoals) skills.insert(sg.skill);
      std::string names;
      for (const std::string& k : skills) names += (names.empty() ? "" : ", ") + k;
      throw_not_found("skill: unknown skill \"" + r.skill() + "\" (skills: " + names + ")");
    }
  } else {
    if (r.level().empty()) throw_invalid("level: required for HIGH_LEVEL and BASELINE");
    c.task = registry.find(r.level());
    if (!c.task) {
      throw_not_found("level: unknown level \"" + r.level() +
                      "\" (levels: " + task_names(registry) + ")");
    }
    if (!r.skill().empty()) throw_invalid("skill: only for SKILL");
    if (c.task->declared() && c.target != TrainTarget::kHighLevel) {
      throw_precondition("target: task " + c.task->name +
                         " is declared by its robots and has no simulator here: only its "
                         "HIGH_LEVEL policy trains, from their reports");
    }
    if (c.task->declared() && r.source() != v1::EXPERIENCE_SOURCE_REPORTED) {
      throw_precondition("source: task " + c.task->name +
                         " is declared by its robots and has no simulator here: train it with "
                         "source REPORTED (from the episodes its robots report)");
    }
    if (c.task->declared() && !r.lm_preset().empty() &&
        r.lm_preset() != c.task->own_model->preset) {
      throw_invalid("lm_preset: task " + c.task->name + " is declared with the " +
                    c.task->own_model->preset + " model, not " + r.lm_preset());
    }
    if (c.task->declared()) r.set_lm_preset(c.task->own_model->preset);
  }
  switch (r.source()) {
    case v1::EXPERIENCE_SOURCE_UNSPECIFIED:
      r.set_source(v1::EXPERIENCE_SOURCE_SIMULATED);
      [[fallthrough]];
    case v1::EXPERIENCE_SOURCE_SIMULATED:
      c.source = ExperienceSource::kSimulated;
      break;
    case v1::EXPERIENCE_SOURCE_REPORTED:
      c.source = ExperienceSource::kReported;
      break;
    default:
      throw_invalid("source: unknown value " + std::to_string(r.source()));
  }
  switch (r.lm_mode()) {
    case v1::LM_MODE_UNSPECIFIED:
      r.set_lm_mode(v1::LM_MODE_RANDOM_INIT);
      [[fallthrough]];
    case v1::LM_MODE_RANDOM_INIT:
      c.lm_mode = LmMode::kRandomInit;
      break;
    case v1::LM_MODE_TUNE_ALL:
      c.lm_mode = LmMode::kTuneAll;
      break;
    case v1::LM_MODE_FROZEN_ALL:
      c.lm_mode = LmMode::kFrozenAll;
      break;
    default:
      throw_invalid("lm_mode: unknown value " + std::to_string(r.lm_mode()));
  }
  if (r.lm_preset().empty()) r.set_lm_preset("small");
  if (r.lm_preset() != "small" && r.lm_preset() != "distilgpt2") {
    throw_invalid("lm_preset: \"" + r.lm_preset() + "\" is not \"small\" or \"distilgpt2\"");
  }
  c.lm_preset = r.lm_preset();
  c.history_mode = c.task
                       ? task_history_mode("history_mode", r.history_mode(), *c.task, default_mode)
                       : history_mode_from_proto("history_mode", r.history_mode(), default_mode);
  r.set_history_mode(history_mode_to_proto(c.history_mode));
  if (!std::isfinite(r.lr()) || r.lr() < 0.0F || r.lr() > 1.0F) {
    throw_invalid("lr: must be in [0, 1]");
  }
  if (r.lr() == 0.0F) r.set_lr(1e-4F);
  c.lr = r.lr();
  if (r.frames() == 0) r.set_frames(1'000'000);
  if (r.frames() > 10'000'000'000ULL) throw_invalid("frames: exceeds 1e10");
  c.frames = r.frames();
  if (r.seed() == 0) r.set_seed(1);
  c.seed = r.seed();
  if (r.episodes_per_iteration() == 0) r.set_episodes_per_iteration(4);
  if (r.minibatch_episodes() == 0) r.set_minibatch_episodes(4);
  if (r.epochs() == 0) r.set_epochs(4);
  if (r.skill_budget_steps() == 0) r.set_skill_budget_steps(16);
  if (r.episodes_per_iteration() > 100'000) throw_invalid("episodes_per_iteration: exceeds 100000");
  if (r.minibatch_episodes() > r.episodes_per_iteration()) {
    throw_invalid("minibatch_episodes: " + std::to_string(r.minibatch_episodes()) +
                  " exceeds episodes_per_iteration " + std::to_string(r.episodes_per_iteration()));
  }
  if (r.epochs() > 1000) throw_invalid("epochs: exceeds 1000");
  if (r.skill_budget_steps() > 10'000) throw_invalid("skill_budget_steps: exceeds 10000");
  if (r.eval_interval_frames() == 0)
    r.set_eval_interval_frames(std::max<std::uint64_t>(1, r.frames() / 20));
  if (r.eval_episodes() == 0) r.set_eval_episodes(100);
  if (r.eval_episodes() > 1'000'000) throw_invalid("eval_episodes: exceeds 1000000");
  if (r.label().size() > 256) throw_invalid("label: exceeds 256 bytes");
  for (unsigned char ch : r.label()) {
    if (ch < 0x20 || ch == 0x7F) throw_invalid("label: must not hold control characters");
  }
  if (r.eval_interval_frames() > r.frames()) {
    throw_invalid("eval_interval_frames: " + std::to_string(r.eval_interval_frames()) +
                  " exceeds frames " + std::to_string(r.frames()));
  }
  if (r.init_checkpoint().size() > 4096) throw_invalid("init_checkpoint: exceeds 4096 bytes");
  if (!r.init_checkpoint().empty() && !std::filesystem::is_regular_file(r.init_checkpoint())) {
    throw_not_found("init_checkpoint: no such file \"" + r.init_checkpoint() + "\"");
  }
  c.level = r.level();
  c.skill = r.skill();
  c.episodes_per_iteration = r.episodes_per_iteration();
  c.minibatch_episodes = r.minibatch_episodes();
  c.epochs = r.epochs();
  c.skill_budget_steps = r.skill_budget_steps();
  c.eval_interval_frames = r.eval_interval_frames();
  c.eval_episodes = r.eval_episodes();
  c.init_checkpoint = r.init_checkpoint();
  c.publish_during_training = r.publish_during_training();
  switch (r.publish()) {
    case v1::PUBLISH_MODE_UNSPECIFIED:
    case v1::PUBLISH_MODE_IF_BETTER:
      r.set_publish(v1::PUBLISH_MODE_IF_BETTER);
      c.publish = PublishMode::kIfBetter;
      break;
    case v1::PUBLISH_MODE_ALWAYS:
      c.publish = PublishMode::kAlways;
      break;
    case v1::PUBLISH_MODE_NEVER:
      c.publish = PublishMode::kNever;
      break;
    default:
      throw_invalid("publish: unknown value " + std::to_string(r.publish()) +
                    " (IF_BETTER, ALWAYS or NEVER)");
  }
  return c;
}

const char* target_name(TrainTarget t) {
  switch (t) {
    case TrainTarget::kHighLevel:
      return "HIGH_LEVEL";
    case TrainTarget::kSkill:
      return "SKILL";
    case TrainTarget::kBaseline:
      return "BASELINE";
  }
  return "UNKNOWN";
}

}  // namespace vlmhrl::server
