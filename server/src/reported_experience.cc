#include "vlmhrl/server/reported_experience.h"

#include <spdlog/spdlog.h>

namespace vlmhrl::server {

std::vector<ReportedEpisode> StoreExperience::finished_since(const std::string& task_name,
                                                             std::int64_t since_unix_ms,
                                                             std::size_t limit) const {
  std::vector<ReportedEpisode> out;
  const auto task = registry_.find(task_name);
  if (!task) return out;
  for (const Store::FinishedEpisodeRow& row :
       store_.finished_episodes(task_name, since_unix_ms, limit)) {
    try {
      v1::EpisodeStart start;
      if (!start.ParseFromString(row.start_blob)) throw std::runtime_error("bad episode start");
      ReportedEpisode e;
      e.run_id = row.run_id;
      e.episode_id = row.episode_id;
      e.episode_return = row.episode_return;
      e.finished_unix_ms = row.updated_ms;
      e.history_mode =
          task_history_mode("start.history_mode", start.history_mode(), *task, default_mode_);
      e.history.goal = start.goal();
      e.history.initial_observation =
          observation_from_proto("start.initial_observation", start.initial_observation(), limits_);
      for (std::size_t i = 0; i < row.reports.size(); ++i) {
        v1::ReportSubgoalResultRequest r;
        if (!r.ParseFromString(row.reports[i])) throw std::runtime_error("bad stored report");
        e.history.subgoals.push_back(
            record_from_proto("record", r.record(), *task, static_cast<std::uint32_t>(i), limits_));
      }
      out.push_back(std::move(e));
    } catch (const std::exception& ex) {
      spdlog::warn("reported episode {}/{} skipped: {}", row.run_id, row.episode_id, ex.what());
    }
  }
  return out;
}

}  // namespace vlmhrl::server
