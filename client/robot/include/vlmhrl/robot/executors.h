// Skill executors of a simulated robot beyond agent/'s local ones.
#pragma once

#include <grpcpp/grpcpp.h>

#include <memory>
#include <string>

#include "vlmhrl/agent/env_api.h"
#include "vlmhrl/agent/skill_executor.h"
#include "vlmhrl/v1/subgoal.grpc.pb.h"

namespace vlmhrl::robot {

// Runs each primitive step through the server's RunSkill stream (one stream per episode):
// the server's trained skill picks the action; the subgoal oracle and the step budget stay
// local (agent::run_subgoal), as with local skills. A broken stream throws
// std::runtime_error.
class ServerSkillExecutor final : public agent::SkillExecutor {
 public:
  ServerSkillExecutor(v1::SubgoalService::Stub& stub, std::string episode_id);
  ~ServerSkillExecutor() override;
  std::string_view name() const override { return "server"; }
  void begin_subgoal(const agent::Subgoal& subgoal, const std::string& mission,
                     bool reset) override;
  agent::Action act(const agent::Env& env, std::span<const uint8_t> obs,
                    const agent::SubgoalOracle& oracle) override;

 private:
  std::string episode_id_;
  grpc::ClientContext ctx_;
  std::unique_ptr<grpc::ClientReaderWriter<v1::RunSkillRequest, v1::RunSkillResponse>> stream_;
  std::string text_;
  bool reset_ = true;
  bool finished_ = false;
};

// Renders a full-grid frame before every primitive action of `inner` (the caller adds the
// episode's last frame with frame()).
class RecordingExecutor final : public agent::SkillExecutor {
 public:
  RecordingExecutor(agent::SkillExecutor& inner, agent::EpisodeVideo& video, std::string mission);
  std::string_view name() const override { return inner_.name(); }
  void begin_subgoal(const agent::Subgoal& subgoal, const std::string& text, bool reset) override;
  agent::Action act(const agent::Env& env, std::span<const uint8_t> obs,
                    const agent::SubgoalOracle& oracle) override;
  void frame(const agent::Env& env);

 private:
  agent::SkillExecutor& inner_;
  agent::EpisodeVideo& video_;
  std::string mission_, subgoal_, skill_;
};

}  // namespace vlmhrl::robot
