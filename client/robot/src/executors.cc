#include "vlmhrl/robot/executors.h"

#include <chrono>
#include <stdexcept>

#include "vlmhrl/agent/env_api.h"
#include "vlmhrl/robot/records.h"

namespace vlmhrl::robot {

ServerSkillExecutor::ServerSkillExecutor(v1::SubgoalService::Stub& stub, std::string episode_id)
    : episode_id_(std::move(episode_id)) {
  ctx_.set_deadline(std::chrono::system_clock::now() + std::chrono::minutes(30));
  stream_ = stub.RunSkill(&ctx_);
}

ServerSkillExecutor::~ServerSkillExecutor() {
  if (!finished_) {
    stream_->WritesDone();
    (void)stream_->Finish();
  }
}

void ServerSkillExecutor::begin_subgoal(const agent::Subgoal&, const std::string& mission,
                                        bool reset) {
  text_ = mission;
  reset_ = reset;
}

agent::Action ServerSkillExecutor::act(const agent::Env& env, std::span<const uint8_t> obs,
                                       const agent::SubgoalOracle&) {
  v1::RunSkillRequest req;
  req.set_episode_id(episode_id_);
  req.set_subgoal_text(text_);
  *req.mutable_observation() = symbolic_observation(obs.data(), env.agent_dir());
  req.set_reset_memory(reset_);
  reset_ = false;
  v1::RunSkillResponse resp;
  if (!stream_->Write(req) || !stream_->Read(&resp)) {
    stream_->WritesDone();
    const grpc::Status st = stream_->Finish();
    finished_ = true;
    throw std::runtime_error("RunSkill: " +
                             (st.ok() ? std::string("stream ended") : st.error_message()));
  }
  return static_cast<agent::Action>(resp.action());
}

RecordingExecutor::RecordingExecutor(agent::SkillExecutor& inner, agent::EpisodeVideo& video,
                                     std::string mission)
    : inner_(inner), video_(video), mission_(std::move(mission)) {}

void RecordingExecutor::begin_subgoal(const agent::Subgoal& subgoal, const std::string& text,
                                      bool reset) {
  subgoal_ = text;
  skill_ = std::string(agent::skill_name(subgoal.skill));
  inner_.begin_subgoal(subgoal, text, reset);
}

agent::Action RecordingExecutor::act(const agent::Env& env, std::span<const uint8_t> obs,
                                     const agent::SubgoalOracle& oracle) {
  frame(env);
  return inner_.act(env, obs, oracle);
}

void RecordingExecutor::frame(const agent::Env& env) {
  video_.add(agent::add_caption(agent::render_full(env, 24),
                                {mission_, "subgoal: " + subgoal_ + "  [" + skill_ + ", " +
                                               std::string(inner_.name()) + "]"}));
}

}  // namespace vlmhrl::robot
