#include "vlmhrl/server/store.h"

#include <sqlite3.h>

#include <chrono>
#include <stdexcept>

namespace vlmhrl::server {
namespace {

// A prepared statement that finalizes itself.
class Stmt {
 public:
  Stmt(sqlite3* db, const char* sql) : db_(db) {
    if (sqlite3_prepare_v2(db, sql, -1, &s_, nullptr) != SQLITE_OK) {
      throw std::runtime_error(std::string("sqlite prepare: ") + sqlite3_errmsg(db));
    }
  }
  ~Stmt() { sqlite3_finalize(s_); }
  Stmt(const Stmt&) = delete;
  Stmt& operator=(const Stmt&) = delete;
  Stmt& text(int i, const std::string& v) {
    sqlite3_bind_text(s_, i, v.data(), static_cast<int>(v.size()), SQLITE_TRANSIENT);
    return *this;
  }
  Stmt& blob(int i, const std::string& v) {
    sqlite3_bind_blob(s_, i, v.data(), static_cast<int>(v.size()), SQLITE_TRANSIENT);
    return *this;
  }
  Stmt& i64(int i, std::int64_t v) {
    sqlite3_bind_int64(s_, i, v);
    return *this;
  }
  Stmt& real(int i, double v) {
    sqlite3_bind_double(s_, i, v);
    return *this;
  }
  // True while a row is available.
  bool step() {
    const int rc = sqlite3_step(s_);
    if (rc == SQLITE_ROW) return true;
    if (rc == SQLITE_DONE) return false;
    throw std::runtime_error(std::string("sqlite step: ") + sqlite3_errmsg(db_));
  }
  std::int64_t col_i64(int i) const { return sqlite3_column_int64(s_, i); }
  double col_real(int i) const { return sqlite3_column_double(s_, i); }
  std::string col_text(int i) const { return col_blob(i); }
  std::string col_blob(int i) const {
    const void* p = sqlite3_column_blob(s_, i);
    const int n = sqlite3_column_bytes(s_, i);
    return p == nullptr ? std::string() : std::string(static_cast<const char*>(p), n);
  }

 private:
  sqlite3* db_;
  sqlite3_stmt* s_ = nullptr;
};

// Rolls back unless committed.
class Transaction {
 public:
  explicit Transaction(sqlite3* db) : db_(db) { run("BEGIN IMMEDIATE"); }
  ~Transaction() {
    if (!done_) sqlite3_exec(db_, "ROLLBACK", nullptr, nullptr, nullptr);
  }
  Transaction(const Transaction&) = delete;
  Transaction& operator=(const Transaction&) = delete;
  void commit() {
    run("COMMIT");
    done_ = true;
  }

 private:
  void run(const char* sql) {
    char* err = nullptr;
    if (sqlite3_exec(db_, sql, nullptr, nullptr, &err) != SQLITE_OK) {
      std::string msg = err ? err : "unknown";
      sqlite3_free(err);
      throw std::runtime_error(std::string("sqlite ") + sql + ": " + msg);
    }
  }
  sqlite3* db_;
  bool done_ = false;
};

std::int64_t now_ms() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

}  // namespace

Store::Store(const std::string& path) : path_(path) {
  if (sqlite3_open_v2(path.c_str(), &db_,
                      SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_FULLMUTEX,
                      nullptr) != SQLITE_OK) {
    std::string msg = db_ ? sqlite3_errmsg(db_) : "out of memory";
    sqlite3_close(db_);
    db_ = nullptr;
    throw std::runtime_error("db_path " + path + ": cannot open: " + msg);
  }
  sqlite3_busy_timeout(db_, 5000);
  try {
    exec("PRAGMA journal_mode=WAL");
    exec("PRAGMA synchronous=FULL");
    exec("PRAGMA foreign_keys=ON");
    exec(
        "CREATE TABLE IF NOT EXISTS episodes ("
        " run_id TEXT NOT NULL, episode_id TEXT NOT NULL, task_name TEXT NOT NULL,"
        " task BLOB NOT NULL, goal TEXT NOT NULL, start BLOB NOT NULL,"
        " training_enabled INTEGER NOT NULL, done INTEGER NOT NULL DEFAULT 0,"
        " episode_return REAL, stored_subgoals INTEGER NOT NULL DEFAULT 0,"
        " created_ms INTEGER NOT NULL, updated_ms INTEGER NOT NULL,"
        " PRIMARY KEY (run_id, episode_id))");
    exec(
        "CREATE TABLE IF NOT EXISTS reports ("
        " run_id TEXT NOT NULL, episode_id TEXT NOT NULL, subgoal_seq INTEGER NOT NULL,"
        " report BLOB NOT NULL, policy_version INTEGER NOT NULL,"
        " training_enabled INTEGER NOT NULL, created_ms INTEGER NOT NULL,"
        " PRIMARY KEY (run_id, episode_id, subgoal_seq),"
        " FOREIGN KEY (run_id, episode_id) REFERENCES episodes(run_id, episode_id))");
    exec(
        "CREATE TABLE IF NOT EXISTS jobs ("
        " id TEXT PRIMARY KEY, state INTEGER NOT NULL, created_ms INTEGER NOT NULL,"
        " job BLOB NOT NULL)");
    exec("CREATE TABLE IF NOT EXISTS counters (name TEXT PRIMARY KEY, value INTEGER NOT NULL)");
  } catch (...) {
    sqlite3_close(db_);
    throw;
  }
}

Store::~Store() {
  sqlite3_close(db_);
}

void Store::exec(const char* sql) const {
  char* err = nullptr;
  if (sqlite3_exec(db_, sql, nullptr, nullptr, &err) != SQLITE_OK) {
    std::string msg = err ? err : "unknown";
    sqlite3_free(err);
    throw std::runtime_error("db " + path_ + ": " + msg);
  }
}

std::optional<Store::EpisodeRow> Store::find_episode(const std::string& run_id,
                                                     const std::string& episode_id) const {
  std::lock_guard lock(mu_);
  Stmt s(db_, "SELECT task, done, stored_subgoals FROM episodes WHERE run_id=? AND episode_id=?");
  s.text(1, run_id).text(2, episode_id);
  if (!s.step()) return std::nullopt;
  EpisodeRow row;
  row.task_blob = s.col_blob(0);
  row.done = s.col_i64(1) != 0;
  row.stored_subgoals = static_cast<std::uint32_t>(s.col_i64(2));
  return row;
}

struct Store::PendingReport {
  const ReportRow* row;
  PutOutcome out;
  std::exception_ptr error;
  bool done = false;
};

Store::PutOutcome Store::put_report(const ReportRow& r) {
  PendingReport mine{&r, {}, nullptr, false};
  std::unique_lock lock(group_mu_);
  pending_.push_back(&mine);
  while (!mine.done) {
    if (committing_) {
      group_cv_.wait(lock);
      continue;
    }
    committing_ = true;
    std::vector<PendingReport*> batch;
    batch.swap(pending_);
    lock.unlock();
    commit_reports(batch);
    lock.lock();
    committing_ = false;
    group_cv_.notify_all();
  }
  if (mine.error) std::rethrow_exception(mine.error);
  return mine.out;
}

void Store::commit_reports(const std::vector<PendingReport*>& batch) {
  try {
    std::lock_guard lock(mu_);
    Transaction tx(db_);
    for (PendingReport* p : batch) {
      exec("SAVEPOINT report");
      try {
        p->out = apply_report(*p->row);
        exec("RELEASE report");
      } catch (...) {
        p->error = std::current_exception();
        exec("ROLLBACK TO report");
        exec("RELEASE report");
      }
    }
    tx.commit();
  } catch (...) {
    // Nothing of the batch is stored: every report in it fails.
    for (PendingReport* p : batch) {
      if (!p->error) p->error = std::current_exception();
    }
  }
  std::lock_guard lock(group_mu_);
  for (PendingReport* p : batch) p->done = true;
}

Store::PutOutcome Store::apply_report(const ReportRow& r) {
  PutOutcome out;
  bool exists = false;
  bool done = false;
  {
    Stmt s(db_, "SELECT done, stored_subgoals FROM episodes WHERE run_id=? AND episode_id=?");
    s.text(1, r.run_id).text(2, r.episode_id);
    if (s.step()) {
      exists = true;
      done = s.col_i64(0) != 0;
      out.stored_subgoals = static_cast<std::uint32_t>(s.col_i64(1));
    }
  }
  if (exists && r.subgoal_seq < out.stored_subgoals) {
    Stmt s(db_, "SELECT report FROM reports WHERE run_id=? AND episode_id=? AND subgoal_seq=?");
    s.text(1, r.run_id).text(2, r.episode_id).i64(3, r.subgoal_seq);
    const bool found = s.step();
    out.result =
        found && s.col_blob(0) == r.report_blob ? PutResult::kDuplicate : PutResult::kConflict;
    return out;
  }
  if (!exists && r.subgoal_seq > 0) {
    out.result = PutResult::kUnknownEpisode;
    return out;
  }
  if (exists && r.subgoal_seq > out.stored_subgoals) {
    out.result = PutResult::kGap;
    return out;
  }
  if (done) {
    out.result = PutResult::kEpisodeDone;
    return out;
  }
  const std::int64_t now = now_ms();
  if (!exists) {
    if (!r.start) throw std::invalid_argument("put_report: subgoal_seq 0 without an episode start");
    Stmt s(db_,
           "INSERT INTO episodes (run_id, episode_id, task_name, task, goal, start,"
           " training_enabled, created_ms, updated_ms) VALUES (?,?,?,?,?,?,?,?,?)");
    s.text(1, r.run_id).text(2, r.episode_id).text(3, r.start->task_name);
    s.blob(4, r.start->task_blob).text(5, r.start->goal).blob(6, r.start->start_blob);
    s.i64(7, r.start->training_enabled ? 1 : 0).i64(8, now).i64(9, now);
    s.step();
  }
  {
    Stmt s(db_,
           "INSERT INTO reports (run_id, episode_id, subgoal_seq, report, policy_version,"
           " training_enabled, created_ms) VALUES (?,?,?,?,?,?,?)");
    s.text(1, r.run_id).text(2, r.episode_id).i64(3, r.subgoal_seq).blob(4, r.report_blob);
    s.i64(5, static_cast<std::int64_t>(r.policy_version)).i64(6, r.training_enabled ? 1 : 0);
    s.i64(7, now);
    s.step();
  }
  {
    Stmt s(db_,
           "UPDATE episodes SET stored_subgoals=stored_subgoals+1, done=?, episode_return=?,"
           " updated_ms=? WHERE run_id=? AND episode_id=?");
    s.i64(1, r.episode_done ? 1 : 0);
    if (r.episode_done) {
      s.real(2, r.episode_return);
    } else {
      s.real(2, 0.0);
    }
    s.i64(3, now).text(4, r.run_id).text(5, r.episode_id);
    s.step();
  }
  out.result = PutResult::kStored;
  out.stored_subgoals += 1;
  return out;
}

std::vector<std::string> Store::episode_reports(const std::string& run_id,
                                                const std::string& episode_id) const {
  std::lock_guard lock(mu_);
  Stmt s(db_, "SELECT report FROM reports WHERE run_id=? AND episode_id=? ORDER BY subgoal_seq");
  s.text(1, run_id).text(2, episode_id);
  std::vector<std::string> out;
  while (s.step()) out.push_back(s.col_blob(0));
  return out;
}

std::vector<Store::FinishedEpisodeRow> Store::finished_episodes(const std::string& task_name,
                                                                std::int64_t since_ms,
                                                                std::size_t limit) const {
  std::lock_guard lock(mu_);
  std::vector<FinishedEpisodeRow> out;
  {
    Stmt s(db_,
           "SELECT run_id, episode_id, start, episode_return, updated_ms FROM episodes"
           " WHERE task_name=? AND done=1 AND training_enabled=1 AND updated_ms>=?"
           // Episodes finished within the same millisecond keep their finishing order: the
           // report that finished an episode is its newest row in reports.
           " ORDER BY updated_ms, (SELECT MAX(r.rowid) FROM reports r WHERE"
           " r.run_id=episodes.run_id AND r.episode_id=episodes.episode_id), rowid LIMIT ?");
    s.text(1, task_name).i64(2, since_ms).i64(3, static_cast<std::int64_t>(limit));
    while (s.step()) {
      FinishedEpisodeRow r;
      r.run_id = s.col_text(0);
      r.episode_id = s.col_text(1);
      r.start_blob = s.col_blob(2);
      r.episode_return = s.col_real(3);
      r.updated_ms = s.col_i64(4);
      out.push_back(std::move(r));
    }
  }
  for (FinishedEpisodeRow& r : out) {
    Stmt s(db_, "SELECT report FROM reports WHERE run_id=? AND episode_id=? ORDER BY subgoal_seq");
    s.text(1, r.run_id).text(2, r.episode_id);
    while (s.step()) r.reports.push_back(s.col_blob(0));
  }
  return out;
}

std::uint64_t Store::count_reports() const {
  std::lock_guard lock(mu_);
  Stmt s(db_, "SELECT COUNT(*) FROM reports");
  s.step();
  return static_cast<std::uint64_t>(s.col_i64(0));
}

std::uint64_t Store::count_episodes() const {
  std::lock_guard lock(mu_);
  Stmt s(db_, "SELECT COUNT(*) FROM episodes");
  s.step();
  return static_cast<std::uint64_t>(s.col_i64(0));
}

std::uint64_t Store::next_job_number() {
  std::lock_guard lock(mu_);
  Transaction tx(db_);
  std::uint64_t n = 0;
  {
    Stmt s(db_, "SELECT value FROM counters WHERE name='job_number'");
    if (s.step()) n = static_cast<std::uint64_t>(s.col_i64(0));
  }
  ++n;
  {
    Stmt s(db_, "INSERT OR REPLACE INTO counters (name, value) VALUES ('job_number', ?)");
    s.i64(1, static_cast<std::int64_t>(n));
    s.step();
  }
  tx.commit();
  return n;
}

void Store::put_job(const std::string& id, int state, std::int64_t created_ms,
                    const std::string& blob) {
  std::lock_guard lock(mu_);
  Stmt s(db_, "INSERT OR REPLACE INTO jobs (id, state, created_ms, job) VALUES (?,?,?,?)");
  s.text(1, id).i64(2, state).i64(3, created_ms).blob(4, blob);
  s.step();
}

std::vector<std::string> Store::load_jobs() const {
  std::lock_guard lock(mu_);
  Stmt s(db_, "SELECT job FROM jobs ORDER BY created_ms, id");
  std::vector<std::string> out;
  while (s.step()) out.push_back(s.col_blob(0));
  return out;
}

std::uint64_t Store::get_counter(const std::string& name) const {
  std::lock_guard lock(mu_);
  Stmt s(db_, "SELECT value FROM counters WHERE name=?");
  s.text(1, name);
  return s.step() ? static_cast<std::uint64_t>(s.col_i64(0)) : 0;
}

void Store::set_counter(const std::string& name, std::uint64_t value) {
  std::lock_guard lock(mu_);
  Stmt s(db_, "INSERT OR REPLACE INTO counters (name, value) VALUES (?, ?)");
  s.text(1, name).i64(2, static_cast<std::int64_t>(value));
  s.step();
}

}  // namespace vlmhrl::server
