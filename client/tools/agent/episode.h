// One episode of a simulated robot against the server: the loop of ProposeSubgoal, the
// skill run locally (or through RunSkill), ReportSubgoalResult; with what the episodes share.
#pragma once

#include <atomic>
#include <cstdint>
#include <fstream>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "vlmhrl/agent/env_api.h"
#include "vlmhrl/agent/pretrained_skills.h"
#include "vlmhrl/agent/skills_api.h"
#include "vlmhrl/client/client.h"
#include "vlmhrl/robot/records.h"

namespace vlmhrl::robot_tool {

struct Options {
  std::string server = "127.0.0.1:50051";
  std::string level = "DiscoverHiddenBallBlueBoxR2";
  std::string task;  // default: the level
  int episodes = 10;
  int concurrency = 1;
  std::uint64_t seed = 1;
  std::string history = "abstract";
  bool greedy = false;
  bool eval = false;  // training_enabled = false
  int budget = 16;
  std::string skills = "oracle";
  std::string skills_dir;
  std::string record;
  std::string run_id;
  std::string ack_log;
  double retry_s = 60.0;
  bool tls = false;
  std::string ca_file, cert_file, key_file;
  int timeout_ms = 10000;
  bool quiet = false;
  std::string observations = "symbolic";  // symbolic | png | raw (robot::ObservationFormat)
  int image_size = 56;
};

struct EpisodeResult {
  bool finished = false;  // reached the env's end
  bool error = false;
  bool truncated = false;  // cut off at the model's capacity
  double ret = 0.0;
  int subgoals = 0;
  int frames = 0;
  std::string error_message;
};

struct Shared {
  const Options& o;
  client::Client& client;
  v1::SubgoalService::Stub* stub;
  const agent::Level& level;
  std::string run_id;
  v1::Task task;
  v1::HistoryMode mode;
  robot::ObservationFormat format;
  std::mutex mu;
  std::ofstream ack;
  std::vector<double> latencies_ms;
  std::atomic<std::uint64_t> retries{0};
  std::atomic<std::uint64_t> reports{0}, duplicates{0}, cache_hits{0}, proposals{0};
  std::atomic<std::uint64_t> max_version{0};
#ifdef VLMHRL_HAVE_SKILLS
  std::shared_ptr<const agent::SkillLibrary> library{};  // --skills pretrained
#endif
};

// Plays episode `index` (env seed o.seed + index) to its end, recording it into `video` when
// given. Errors of the server end the episode (EpisodeResult::error); capacity (OUT_OF_RANGE)
// cuts it, as the trainer does.
EpisodeResult run_episode(Shared& s, int index, agent::EpisodeVideo* video);

}  // namespace vlmhrl::robot_tool
