// Plain C++ mirrors of the wire contract's episode, task and proposal messages.
//
// This is the policy seam's vocabulary: it knows nothing of gRPC, protobuf or tensors, so
// the agent/ and model/ modules can implement SubgoalPolicy against it alone. The server
// translates proto <-> these structs in one place (convert.cc), where all validation
// happens: a policy receives only histories that passed it.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace vlmhrl::server {

// BabyAI's egocentric symbolic view: 7x7x3 bytes indexed (x*7 + y)*3 + channel.
inline constexpr int kViewSize = 7;
inline constexpr int kViewChannels = 3;
inline constexpr std::size_t kSymbolicBytes = kViewSize * kViewSize * kViewChannels;  // 147
// Largest value of each channel: object type, colour, state.
inline constexpr std::uint8_t kMaxObjectType = 10;
inline constexpr std::uint8_t kMaxColour = 5;
inline constexpr std::uint8_t kMaxState = 2;

// A decoded camera image, 8-bit RGB, row-major, rgb.size() == width * height * 3.
struct RgbImage {
  int width = 0;
  int height = 0;
  std::vector<std::uint8_t> rgb;
};

// One observation: a symbolic view or a decoded image.
struct Observation {
  enum class Kind { kSymbolic, kImage };
  Kind kind = Kind::kSymbolic;
  std::array<std::uint8_t, kSymbolicBytes> grid{};  // valid when kind == kSymbolic
  RgbImage image;                                   // valid when kind == kImage
  std::uint8_t direction = 0;                       // 0 east, 1 south, 2 west, 3 north
};

enum class HistoryMode { kFull = 1, kAbstract = 2 };
enum class LmMode { kRandomInit = 1, kTuneAll = 2, kFrozenAll = 3 };
enum class SubgoalStatus { kInProgress = 1, kSuccess = 2, kFailure = 3 };

// One finished (or interrupted) subgoal of an episode.
struct SubgoalRecord {
  std::uint32_t subgoal_seq = 0;
  std::uint32_t subgoal_id = 0;  // index into TaskSpec::subgoals
  std::string subgoal_text;
  std::string skill;
  std::uint32_t start_step = 0;
  std::uint32_t end_step = 0;
  std::vector<Observation> observations;  // post-action observations, in order
  SubgoalStatus status = SubgoalStatus::kInProgress;
  double reward = 0.0;
  std::uint64_t policy_version = 0;
  float log_prob = 0.0F;
  float value = 0.0F;
};

// An episode's history up to a subgoal boundary.
struct EpisodeHistory {
  std::string goal;
  Observation initial_observation;
  std::vector<SubgoalRecord> subgoals;  // subgoals[i].subgoal_seq == i
};

// One entry of a task's subgoal set.
struct SubgoalSpec {
  std::string text;   // e.g. "open the blue box"
  std::string skill;  // e.g. "OpenBox"
};

// The policy of its own a declared task is served by (task_json.h): what it reads and the
// model it starts as. Its actor has one output per subgoal of the task.
struct TaskModelSpec {
  bool rgb = false;               // RGB camera images; false: 7x7x3 symbolic views
  std::uint32_t image_size = 56;  // rgb: side of the square images it reads, a multiple of 7
  std::string preset = "small";   // "small" or "distilgpt2"
  std::uint64_t seed = 1;         // of its fresh weights
};

// A subgoal set a proposal chooses from: a named task, or a custom list (name empty).
//
// A declared task (a robot team's, from a task file) also names the goals it accepts, the
// history mode its policy reads, and its own model. It has no simulator in the server: it is
// trained from the robots' reports alone, and its subgoals stay out of the vocabulary custom
// lists draw from (its texts and skills are the robot's, not the server's skill library's).
struct TaskSpec {
  std::string name;
  std::vector<SubgoalSpec> subgoals;          // in id order
  std::vector<std::string> goals{};           // declared: the goal texts it accepts (empty: any)
  std::optional<HistoryMode> history_mode{};  // declared: requests and jobs read this mode
  std::optional<TaskModelSpec> own_model{};   // set exactly for a declared task
  bool declared() const { return own_model.has_value(); }
};

}  // namespace vlmhrl::server
