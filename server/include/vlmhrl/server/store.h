// Durable storage in one embedded SQLite database (WAL, synchronous=FULL): episodes and
// their reported subgoals (idempotent on (run_id, episode_id, subgoal_seq)), training jobs,
// and small counters. A call that returns has committed: an acknowledged report or job
// record survives a crash or restart. Thread-safe (one connection behind a mutex). Reports
// that arrive together are committed together (group commit: one transaction and one fsync
// for all of them, each in its own savepoint), so many robots do not queue behind the disk.
#pragma once

#include <condition_variable>
#include <cstdint>
#include <exception>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

struct sqlite3;

namespace vlmhrl::server {

class Store {
 public:
  // Opens (creating if needed) the database; throws std::runtime_error naming the path.
  explicit Store(const std::string& path);
  ~Store();
  Store(const Store&) = delete;
  Store& operator=(const Store&) = delete;

  struct EpisodeStartRow {
    std::string task_name;  // empty for a custom task
    std::string task_blob;  // serialized vlmhrl.v1.Task
    std::string goal;
    std::string start_blob;  // serialized vlmhrl.v1.EpisodeStart
    bool training_enabled = false;
  };
  struct EpisodeRow {
    std::string task_blob;
    bool done = false;
    std::uint32_t stored_subgoals = 0;
  };
  std::optional<EpisodeRow> find_episode(const std::string& run_id,
                                         const std::string& episode_id) const;

  struct ReportRow {
    std::string run_id;
    std::string episode_id;
    std::uint32_t subgoal_seq = 0;
    std::optional<EpisodeStartRow> start;  // required for subgoal_seq 0
    std::string report_blob;               // the deterministic serialized request
    std::uint64_t policy_version = 0;
    bool training_enabled = false;
    bool episode_done = false;
    double episode_return = 0.0;
  };
  enum class PutResult {
    kStored,          // new, committed
    kDuplicate,       // the same report was already stored; nothing changed
    kConflict,        // a different report is stored under the same key
    kUnknownEpisode,  // subgoal_seq > 0 and no episode
    kGap,             // subgoal_seq > stored subgoals
    kEpisodeDone,     // the episode already ended
  };
  struct PutOutcome {
    PutResult result = PutResult::kStored;
    std::uint32_t stored_subgoals = 0;  // after the call
  };
  // Checks and stores atomically: returns once the report's transaction has committed (one
  // shared with the reports that arrived meanwhile; a failing report fails alone).
  PutOutcome put_report(const ReportRow& row);

  // The stored report blobs of an episode in subgoal_seq order.
  std::vector<std::string> episode_reports(const std::string& run_id,
                                           const std::string& episode_id) const;
  struct FinishedEpisodeRow {
    std::string run_id;
    std::string episode_id;
    std::string start_blob;            // serialized vlmhrl.v1.EpisodeStart
    std::vector<std::string> reports;  // serialized requests in subgoal_seq order
    double episode_return = 0.0;
    std::int64_t updated_ms = 0;
  };
  // Done, training-enabled episodes of a named task updated at or after `since_ms`, in
  // (updated_ms, insertion) order, at most `limit`.
  std::vector<FinishedEpisodeRow> finished_episodes(const std::string& task_name,
                                                    std::int64_t since_ms, std::size_t limit) const;
  std::uint64_t count_reports() const;
  std::uint64_t count_episodes() const;

  // Jobs: the serialized vlmhrl.v1.TrainJob keyed by id.
  std::uint64_t next_job_number();  // 1, 2, ... persisted
  void put_job(const std::string& id, int state, std::int64_t created_ms, const std::string& blob);
  std::vector<std::string> load_jobs() const;  // oldest first

  // Named counters (e.g. the highest policy version ever published).
  std::uint64_t get_counter(const std::string& name) const;
  void set_counter(const std::string& name, std::uint64_t value);

 private:
  void exec(const char* sql) const;
  // The checks and writes of one report, inside the caller's transaction (caller holds mu_).
  PutOutcome apply_report(const ReportRow& row);
  struct PendingReport;
  // Commits `batch` in one transaction and fills in each report's outcome or error.
  void commit_reports(const std::vector<PendingReport*>& batch);
  sqlite3* db_ = nullptr;
  std::string path_;
  mutable std::mutex mu_;
  // Group commit: reports wait here while another thread commits; the first to find no
  // commit in progress commits everything queued.
  std::mutex group_mu_;
  std::condition_variable group_cv_;
  std::vector<PendingReport*> pending_;
  bool committing_ = false;
};

}  // namespace vlmhrl::server
