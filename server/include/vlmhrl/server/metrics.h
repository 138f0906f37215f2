// Prometheus metrics of the server (prometheus-cpp, pull). Kept behind this small
// interface so prometheus templates stay out of the rest of the server.
#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include "vlmhrl/server/policy.h"

namespace vlmhrl::server {

class Metrics {
 public:
  // Serves /metrics on `listen` ("host:port"; empty: collect without serving).
  explicit Metrics(const std::string& listen);
  ~Metrics();
  Metrics(const Metrics&) = delete;
  Metrics& operator=(const Metrics&) = delete;

  // One finished RPC: method name (e.g. "ProposeSubgoal"), status code name, latency.
  void observe_rpc(const std::string& method, const std::string& code, double seconds);
  void set_queue_depth(std::size_t depth);
  void set_active_episodes(std::size_t episodes);
  // Newly stored reports (counted in both the process's and the database's totals).
  void add_reports_stored(std::uint64_t n);
  // The database's total at start.
  void set_reports_total(std::uint64_t n);
  void set_policy_version(const std::string& task, std::uint64_t version);
  void set_batch_size(std::size_t n);
  // One answered proposal; cache_hit: the policy's per-episode cache served part of it.
  void observe_proposal(bool cache_hit);
  // The serving policy's cache, sampled after proposals: `task` names the task whose own policy
  // it is, "" the default policy (which serves every task without one of its own).
  void set_policy_cache(const std::string& task, const PolicyCacheStats& stats);
  void set_job_progress(const std::string& job_id, std::uint64_t frames, std::uint64_t target);
  // A configured limit was hit ("queue_depth", "deadline", ...).
  void limit_hit(const std::string& limit);

  // The text exposition of every metric (what /metrics serves).
  std::string scrape() const;
  // The bound port of the endpoint (0 when not serving).
  int port() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace vlmhrl::server
