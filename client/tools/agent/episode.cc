#include "episode.h"

#include <chrono>
#include <stdexcept>

#include "vlmhrl/agent/env_api.h"
#include "vlmhrl/agent/pretrained_skills.h"
#include "vlmhrl/robot/executors.h"
#include "vlmhrl/robot/records.h"
#include "vlmhrl/robot/retry.h"

namespace vlmhrl::robot_tool {

using Clock = std::chrono::steady_clock;

EpisodeResult run_episode(Shared& s, int index, agent::EpisodeVideo* video) {
  const Options& o = s.o;
  EpisodeResult res;
  agent::Env e;
  s.level.reset(e, o.seed + static_cast<std::uint64_t>(index));
  const std::string episode_id = "ep-" + std::to_string(o.seed) + "-" + std::to_string(index);
  std::unique_ptr<agent::SkillExecutor> oracle;
  if (o.skills == "server") {
    oracle = std::make_unique<robot::ServerSkillExecutor>(*s.stub, episode_id);
#ifdef VLMHRL_HAVE_SKILLS
  } else if (s.library) {
    oracle = std::make_unique<agent::PretrainedSkillExecutor>(s.library);
#endif
  } else {
    oracle = agent::make_skill_executor(o.skills);
  }
  std::unique_ptr<robot::RecordingExecutor> recorder;
  if (video) recorder = std::make_unique<robot::RecordingExecutor>(*oracle, *video, e.mission());
  agent::SkillExecutor& executor = recorder ? static_cast<agent::SkillExecutor&>(*recorder)
                                            : static_cast<agent::SkillExecutor&>(*oracle);

  v1::History history;
  history.set_goal(e.mission());
  uint8_t obs0[agent::kObservationBytes];
  e.observe(obs0);
  *history.mutable_initial_observation() = robot::observation(obs0, e.agent_dir(), s.format);
  v1::EpisodeStart start;
  *start.mutable_task() = s.task;
  start.set_goal(history.goal());
  *start.mutable_initial_observation() = history.initial_observation();
  start.set_history_mode(s.mode);

  int previous = -1;
  const auto& set = s.level.subgoals();
  for (std::uint32_t seq = 0;; ++seq) {
    v1::ProposeSubgoalRequest req;
    req.set_episode_id(episode_id);
    req.set_run_id(s.run_id);
    req.set_subgoal_seq(seq);
    *req.mutable_task() = s.task;
    *req.mutable_history() = history;
    req.set_history_mode(s.mode);
    req.set_greedy(o.greedy);
    req.set_training_enabled(!o.eval);
    v1::ProposeSubgoalResponse resp;
    grpc::Status st = robot::with_retries(o.retry_s, s.retries, [&](int* hint_ms) {
      const auto t0 = Clock::now();
      grpc::Status r = s.client.propose(req, &resp, hint_ms);
      if (r.ok()) {
        const double ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
        std::lock_guard lock(s.mu);
        s.latencies_ms.push_back(ms);
      }
      return r;
    });
    if (st.error_code() == grpc::StatusCode::OUT_OF_RANGE && seq > 0) {
      // The history outgrew the model's token or image capacity: the episode is cut off
      // there (return 0), as the trainer does.
      res.truncated = true;
      res.finished = true;
      res.ret = 0.0;
      return res;
    }
    if (!st.ok()) {
      res.error = true;
      res.error_message =
          "ProposeSubgoal " + client::status_code_name(st.error_code()) + ": " + st.error_message();
      return res;
    }
    ++s.proposals;
    if (resp.cache_hit()) ++s.cache_hits;
    std::uint64_t v = s.max_version.load();
    while (resp.policy_version() > v &&
           !s.max_version.compare_exchange_weak(v, resp.policy_version())) {
    }
    if (resp.subgoal_id() >= set.size()) {
      res.error = true;
      res.error_message = "the server proposed subgoal id " + std::to_string(resp.subgoal_id()) +
                          " outside the level's set";
      return res;
    }
    const agent::Subgoal& sg = set[resp.subgoal_id()];
    const int start_step = e.step_count();
    const agent::SubgoalRun run = agent::run_subgoal(e, sg, previous, executor, o.budget);
    previous = sg.id;
    res.frames += run.steps;
    res.ret += run.last_reward;
    ++res.subgoals;

    v1::SubgoalRecord* rec = history.add_subgoals();
    *rec = robot::subgoal_record(seq, sg, run, start_step, e.step_count(), e.agent_dir(), s.format);
    rec->set_skill(resp.skill());
    rec->set_policy_version(resp.policy_version());
    rec->set_log_prob(resp.log_prob());
    rec->set_value(resp.value());

    v1::ReportSubgoalResultRequest rep;
    rep.set_episode_id(episode_id);
    rep.set_run_id(s.run_id);
    *rep.mutable_record() = *rec;
    if (seq == 0) *rep.mutable_start() = start;
    rep.set_episode_done(run.episode_done);
    rep.set_episode_return(res.ret);
    rep.set_training_enabled(!o.eval);
    v1::ReportSubgoalResultResponse ack;
    st = robot::with_retries(o.retry_s, s.retries,
                             [&](int* hint_ms) { return s.client.report(rep, &ack, hint_ms); });
    if (!st.ok()) {
      res.error = true;
      res.error_message = "ReportSubgoalResult " + client::status_code_name(st.error_code()) +
                          ": " + st.error_message();
      return res;
    }
    ++s.reports;
    if (ack.duplicate()) ++s.duplicates;
    if (s.ack.is_open()) {
      std::lock_guard lock(s.mu);
      s.ack << s.run_id << ' ' << episode_id << ' ' << seq << '\n' << std::flush;
    }
    if (run.episode_done) {
      if (recorder) recorder->frame(e);
      res.finished = true;
      return res;
    }
  }
}

}  // namespace vlmhrl::robot_tool
