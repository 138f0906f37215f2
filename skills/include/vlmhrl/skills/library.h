// The skill library: which skill serves which subgoal (docs/design/high-level-policy.md §6.1), the
// shipped skill networks (skills/pretrained/<Skill>.safetensors), and batched eval-mode inference
// for many concurrent episodes with the skill-memory rule of docs/design/high-level-policy.md §6.2.
//
// - SkillLibrary holds the loaded networks and their vocabularies. It is immutable after
//   loading and may be shared by any number of threads.
// - SkillRunner runs skills for a fixed number of episode slots. Each slot has its own LSTM
//   memory and remembers its previous subgoal id: begin_subgoal() resets the memory to zero
//   only when the new subgoal's id differs from the previous one's (or the slot starts an
//   episode). act() runs every requested slot in one eval-mode forward per skill (BatchNorm
//   on running statistics, so a slot's result does not depend on which other slots share the
//   batch) and returns argmax actions. A runner is used by one thread at a time; it owns
//   copies of the networks it has used.
#pragma once

#include <array>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "vlmhrl/env/subgoals.h"
#include "vlmhrl/skills/acmodel.h"
#include "vlmhrl/skills/checkpoint.h"
#include "vlmhrl/skills/vocab.h"

namespace vlmhrl::skills {

// The skill that serves a subgoal: its skill type
// (docs/design/high-level-policy.md §6.1, §6.2 rule 1).
inline env::Skill skill_for(const env::Subgoal& subgoal) {
  return subgoal.skill;
}
// The skill named by a subgoal's vocabulary or runtime text: "open the blue door" (OpenDoor),
// "open the red box" (OpenBox), "pass the ..." (PassDoor), "pick up the ..." (Pickup),
// "go to the ..." (GoTo), "drop next to ..." and "drop the X next to ..." (DropNextTo),
// "drop the X" (DropNextNothing). nullopt for any other text.
std::optional<env::Skill> skill_for_text(std::string_view text);

// Provenance of a loaded skill, from its checkpoint's metadata.
struct SkillInfo {
  env::Skill skill = env::Skill::GoTo;
  std::filesystem::path path;  // empty for skills added in memory
  std::string level;           // basic level it was trained on
  int64_t frames = 0;          // training frames
  double eval_success = -1.0;  // success rate of the recorded evaluation (-1: none)
  int eval_episodes = 0;
  Metadata metadata;  // everything in __metadata__
};

class SkillLibrary {
 public:
  // The shipped weights: <source>/skills/pretrained.
  static std::filesystem::path default_dir();
  // Loads dir/<Skill>.safetensors for every skill whose file exists. Throws
  // std::runtime_error naming the file when one of `required` is missing or a file does not
  // load.
  static std::shared_ptr<const SkillLibrary> load(const std::filesystem::path& dir = default_dir(),
                                                  std::span<const env::Skill> required = {});

  SkillLibrary() = default;
  SkillLibrary(const SkillLibrary&) = delete;
  SkillLibrary& operator=(const SkillLibrary&) = delete;

  // Adds (or replaces) a skill with a copy of model's weights and running statistics.
  void add(env::Skill skill, ACModel& model, const Vocab& vocab, SkillInfo info);
  // A new library: this one's skills plus `skill` loaded from `checkpoint` (replacing this
  // library's, if any). The two share the other skills' weights; this one is unchanged.
  // Throws std::runtime_error as load() does.
  std::shared_ptr<const SkillLibrary> with_file(env::Skill skill,
                                                const std::filesystem::path& checkpoint) const;

  bool has(env::Skill skill) const { return entries_[index(skill)] != nullptr; }
  // Loaded skills in vocabulary order.
  std::vector<env::Skill> skills() const;
  // Throws std::invalid_argument when the skill is not loaded.
  const SkillInfo& info(env::Skill skill) const;
  const Vocab& vocab(env::Skill skill) const;
  // True when a loaded skill serves every subgoal of the list.
  bool serves(std::span<const env::Subgoal> subgoals) const;

 private:
  friend class SkillRunner;
  struct Entry {
    std::unique_ptr<ACModel> model;
    Vocab vocab;
    SkillInfo info;
  };
  static size_t index(env::Skill skill) { return static_cast<size_t>(skill); }
  const Entry& entry(env::Skill skill) const;

  // Read-only once added, so libraries made by with_file() share them.
  std::array<std::shared_ptr<const Entry>, env::kNumSkills> entries_;
};

class SkillRunner {
 public:
  SkillRunner(std::shared_ptr<const SkillLibrary> library, int slots);
  ~SkillRunner();
  SkillRunner(const SkillRunner&) = delete;
  SkillRunner& operator=(const SkillRunner&) = delete;

  int slots() const { return static_cast<int>(slots_.size()); }
  const SkillLibrary& library() const { return *library_; }

  // A new episode in the slot: the next begin_subgoal() resets the memory.
  void begin_episode(int slot);
  // Starts a subgoal in the slot. `mission` is its runtime text (env::subgoal_runtime_text),
  // encoded with the serving skill's own vocabulary; words the skill has never seen read
  // row 0 of its word embedding (like an untrained row). The memory is reset to zero iff the
  // slot has no previous subgoal in this episode or subgoal.id differs from the previous
  // subgoal's id. Throws std::invalid_argument when no loaded skill serves the subgoal.
  void begin_subgoal(int slot, const env::Subgoal& subgoal, std::string_view mission);

  // One primitive step for the given slots (each once, each inside a subgoal):
  // observations[j * 147 ..] is slot slots[j]'s observation. Writes actions[j] (argmax) and,
  // when not null, probs[j * 7 ..] (action probabilities) and values[j]. Updates the slots'
  // memories.
  void act(std::span<const int> slots, const uint8_t* observations, int32_t* actions,
           float* probs = nullptr, float* values = nullptr);

  // The slot's memory [h | c] (256 floats), its skill, its previous subgoal id (-1: none).
  std::span<const float> memory(int slot) const;
  env::Skill skill(int slot) const;
  int subgoal_id(int slot) const;

 private:
  struct Slot {
    bool active = false;  // inside a subgoal
    int subgoal_id = -1;  // previous (current) subgoal of the episode, -1 at episode start
    env::Skill skill = env::Skill::GoTo;
    std::vector<int32_t> words;
    std::vector<float> memory;  // [256]
  };
  ACModel& network(env::Skill skill);
  void check_slot(int slot) const;

  std::shared_ptr<const SkillLibrary> library_;
  std::vector<Slot> slots_;
  std::array<std::unique_ptr<ACModel>, env::kNumSkills> nets_;  // lazily copied
  StepCache cache_;
  // Per-call scratch.
  std::vector<int> group_;
  std::vector<uint8_t> obs_;
  std::vector<int32_t> instr_, lens_;
  std::vector<float> mem_;
};

}  // namespace vlmhrl::skills
