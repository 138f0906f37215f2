#include "vlmhrl/skills/library.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <stdexcept>
#include <string>

namespace vlmhrl::skills {

namespace {

bool starts_with(std::string_view s, std::string_view p) {
  return s.size() >= p.size() && s.substr(0, p.size()) == p;
}
bool ends_with(std::string_view s, std::string_view p) {
  return s.size() >= p.size() && s.substr(s.size() - p.size()) == p;
}

double meta_number(const Metadata& m, const std::string& key, double def) {
  auto it = m.find(key);
  if (it == m.end()) return def;
  try {
    return std::stod(it->second);
  } catch (const std::exception&) {
    return def;
  }
}

}  // namespace

std::optional<env::Skill> skill_for_text(std::string_view text) {
  // Mission text may carry a trailing "!" or spaces; the words decide.
  std::string t;
  for (const std::string& w : Vocab::split(text)) {
    if (!t.empty()) t += ' ';
    t += w;
  }
  const std::string_view s = t;
  if (starts_with(s, "open the ")) {
    if (ends_with(s, " door")) return env::Skill::OpenDoor;
    if (ends_with(s, " box")) return env::Skill::OpenBox;
    return std::nullopt;
  }
  if (starts_with(s, "pass the ")) return env::Skill::PassDoor;
  if (starts_with(s, "pick up ")) return env::Skill::Pickup;
  if (starts_with(s, "go to ")) return env::Skill::GoTo;
  if (starts_with(s, "drop next to ")) return env::Skill::DropNextTo;
  if (starts_with(s, "drop ")) {
    return s.find(" next to ") != std::string_view::npos ? env::Skill::DropNextTo
                                                         : env::Skill::DropNextNothing;
  }
  return std::nullopt;
}

// ---- SkillLibrary ------------------------------------------------------------------------

std::filesystem::path SkillLibrary::default_dir() {
  return std::filesystem::path(VLMHRL_SKILLS_PRETRAINED);
}

namespace {

// One skill checkpoint, checked to hold `skill`, added to lib.
void add_file(SkillLibrary& lib, env::Skill skill, const std::filesystem::path& path) {
  const std::string name(env::skill_name(skill));
  ACModel model;
  Vocab vocab;
  Metadata meta;
  try {
    meta = load_checkpoint(path, model, vocab);
  } catch (const std::exception& e) {
    throw std::runtime_error("skill library: cannot load " + path.string() + ": " + e.what());
  }
  auto it = meta.find("skill");
  if (it != meta.end() && it->second != name) {
    throw std::runtime_error("skill library: " + path.string() + " holds skill '" + it->second +
                             "', not " + name);
  }
  SkillInfo info;
  info.skill = skill;
  info.path = path;
  info.level = meta.count("level") ? meta.at("level") : "";
  info.frames = static_cast<int64_t>(meta_number(meta, "frames", 0));
  info.eval_success = meta_number(meta, "eval_success", -1.0);
  info.eval_episodes = static_cast<int>(meta_number(meta, "eval_episodes", 0));
  info.metadata = std::move(meta);
  lib.add(skill, model, vocab, std::move(info));
}

}  // namespace

std::shared_ptr<const SkillLibrary> SkillLibrary::load(const std::filesystem::path& dir,
                                                       std::span<const env::Skill> required) {
  auto lib = std::make_shared<SkillLibrary>();
  for (int k = 0; k < env::kNumSkills; ++k) {
    const auto skill = static_cast<env::Skill>(k);
    const std::string name(env::skill_name(skill));
    const std::filesystem::path path = dir / (name + ".safetensors");
    const bool needed = std::find(required.begin(), required.end(), skill) != required.end();
    if (!std::filesystem::exists(path)) {
      if (needed) {
        throw std::runtime_error("skill library: " + path.string() + " not found (skill " + name +
                                 " is required)");
      }
      continue;
    }
    add_file(*lib, skill, path);
  }
  return lib;
}

std::shared_ptr<const SkillLibrary> SkillLibrary::with_file(
    env::Skill skill, const std::filesystem::path& checkpoint) const {
  auto lib = std::make_shared<SkillLibrary>();
  lib->entries_ = entries_;
  add_file(*lib, skill, checkpoint);
  return lib;
}

void SkillLibrary::add(env::Skill skill, ACModel& model, const Vocab& vocab, SkillInfo info) {
  auto e = std::make_shared<Entry>();
  e->model = std::make_unique<ACModel>();
  e->model->copy_from(model);
  e->vocab = vocab;
  info.skill = skill;
  e->info = std::move(info);
  entries_[index(skill)] = std::move(e);
}

std::vector<env::Skill> SkillLibrary::skills() const {
  std::vector<env::Skill> out;
  for (int k = 0; k < env::kNumSkills; ++k) {
    if (entries_[k]) out.push_back(static_cast<env::Skill>(k));
  }
  return out;
}

const SkillLibrary::Entry& SkillLibrary::entry(env::Skill skill) const {
  const auto& e = entries_[index(skill)];
  if (!e) {
    throw std::invalid_argument("skill library: skill " + std::string(env::skill_name(skill)) +
                                " is not loaded");
  }
  return *e;
}

const SkillInfo& SkillLibrary::info(env::Skill skill) const {
  return entry(skill).info;
}

const Vocab& SkillLibrary::vocab(env::Skill skill) const {
  return entry(skill).vocab;
}

bool SkillLibrary::serves(std::span<const env::Subgoal> subgoals) const {
  return std::all_of(subgoals.begin(), subgoals.end(),
                     [&](const env::Subgoal& sg) { return has(skill_for(sg)); });
}

// ---- SkillRunner -------------------------------------------------------------------------

SkillRunner::SkillRunner(std::shared_ptr<const SkillLibrary> library, int slots)
    : library_(std::move(library)) {
  if (!library_) throw std::invalid_argument("SkillRunner: no library");
  if (slots < 1) {
    throw std::invalid_argument("SkillRunner: slots " + std::to_string(slots) +
                                " must be positive");
  }
  slots_.resize(slots);
  for (Slot& s : slots_) s.memory.assign(kMemorySize, 0.0f);
}

SkillRunner::~SkillRunner() = default;

void SkillRunner::check_slot(int slot) const {
  if (slot < 0 || slot >= slots()) {
    throw std::out_of_range("SkillRunner: slot " + std::to_string(slot) + " outside [0, " +
                            std::to_string(slots()) + ")");
  }
}

ACModel& SkillRunner::network(env::Skill skill) {
  auto& net = nets_[static_cast<size_t>(skill)];
  if (!net) {
    net = std::make_unique<ACModel>();
    net->copy_from(*library_->entry(skill).model);
  }
  return *net;
}

void SkillRunner::begin_episode(int slot) {
  check_slot(slot);
  Slot& s = slots_[slot];
  s.active = false;
  s.subgoal_id = -1;
  std::fill(s.memory.begin(), s.memory.end(), 0.0f);
}

void SkillRunner::begin_subgoal(int slot, const env::Subgoal& subgoal, std::string_view mission) {
  check_slot(slot);
  const env::Skill skill = skill_for(subgoal);
  if (!library_->has(skill)) {
    throw std::invalid_argument("SkillRunner: no loaded skill serves subgoal " +
                                std::to_string(subgoal.id) + " '" + subgoal.text + "' (skill " +
                                std::string(env::skill_name(skill)) + ")");
  }
  const Vocab& vocab = library_->vocab(skill);
  Slot& s = slots_[slot];
  s.words.clear();
  for (const std::string& w : Vocab::split(mission)) s.words.push_back(vocab.find(w));
  if (s.words.empty()) {
    throw std::invalid_argument("SkillRunner: mission '" + std::string(mission) + "' has no words");
  }
  // docs/design/high-level-policy.md §6.2 rule 1: reset only when the subgoal id changes (or the
  // episode starts).
  if (s.subgoal_id < 0 || s.subgoal_id != subgoal.id) {
    std::fill(s.memory.begin(), s.memory.end(), 0.0f);
  }
  s.subgoal_id = subgoal.id;
  s.skill = skill;
  s.active = true;
}

void SkillRunner::act(std::span<const int> slots, const uint8_t* observations, int32_t* actions,
                      float* probs, float* values) {
  const int n = static_cast<int>(slots.size());
  std::vector<uint8_t> seen(slots_.size(), 0);
  for (int j = 0; j < n; ++j) {
    check_slot(slots[j]);
    if (seen[slots[j]]++) {
      throw std::invalid_argument("SkillRunner::act: slot " + std::to_string(slots[j]) +
                                  " requested twice");
    }
    if (!slots_[slots[j]].active) {
      throw std::invalid_argument("SkillRunner::act: slot " + std::to_string(slots[j]) +
                                  " has no subgoal (call begin_subgoal first)");
    }
  }
  for (int k = 0; k < env::kNumSkills; ++k) {
    const auto skill = static_cast<env::Skill>(k);
    group_.clear();  // positions j in the request served by this skill
    for (int j = 0; j < n; ++j) {
      if (slots_[slots[j]].skill == skill) group_.push_back(j);
    }
    if (group_.empty()) continue;
    const int B = static_cast<int>(group_.size());
    int L = 1;
    for (int j : group_) L = std::max(L, static_cast<int>(slots_[slots[j]].words.size()));
    obs_.resize(static_cast<size_t>(B) * kObsBytes);
    instr_.assign(static_cast<size_t>(B) * L, 0);
    lens_.resize(B);
    mem_.resize(static_cast<size_t>(B) * kMemorySize);
    for (int b = 0; b < B; ++b) {
      const int j = group_[b];
      const Slot& s = slots_[slots[j]];
      std::memcpy(obs_.data() + static_cast<size_t>(b) * kObsBytes,
                  observations + static_cast<size_t>(j) * kObsBytes, kObsBytes);
      std::copy(s.words.begin(), s.words.end(), instr_.begin() + static_cast<size_t>(b) * L);
      lens_[b] = static_cast<int32_t>(s.words.size());
      std::copy(s.memory.begin(), s.memory.end(),
                mem_.begin() + static_cast<size_t>(b) * kMemorySize);
    }
    const StepInput in = StepInput::of(B, obs_.data(), instr_.data(), lens_.data(), L, mem_.data());
    network(skill).forward(in, cache_, /*train=*/false);
    for (int b = 0; b < B; ++b) {
      const int j = group_[b];
      Slot& s = slots_[slots[j]];
      const float* z = cache_.logits.data() + static_cast<size_t>(b) * kNumActions;
      actions[j] = static_cast<int32_t>(std::max_element(z, z + kNumActions) - z);
      if (probs) {
        const float m = *std::max_element(z, z + kNumActions);
        double sum = 0.0;
        for (int a = 0; a < kNumActions; ++a) sum += std::exp(static_cast<double>(z[a] - m));
        for (int a = 0; a < kNumActions; ++a) {
          probs[static_cast<size_t>(j) * kNumActions + a] =
              static_cast<float>(std::exp(static_cast<double>(z[a] - m)) / sum);
        }
      }
      if (values) values[j] = cache_.value[b];
      std::copy_n(cache_.memory_out.data() + static_cast<size_t>(b) * kMemorySize, kMemorySize,
                  s.memory.begin());
    }
  }
}

std::span<const float> SkillRunner::memory(int slot) const {
  check_slot(slot);
  return slots_[slot].memory;
}

env::Skill SkillRunner::skill(int slot) const {
  check_slot(slot);
  return slots_[slot].skill;
}

int SkillRunner::subgoal_id(int slot) const {
  check_slot(slot);
  return slots_[slot].subgoal_id;
}

}  // namespace vlmhrl::skills
