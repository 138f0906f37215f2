#include "vlmhrl/server/metrics.h"

#include <prometheus/counter.h>
#include <prometheus/exposer.h>
#include <prometheus/gauge.h>
#include <prometheus/histogram.h>
#include <prometheus/registry.h>
#include <prometheus/text_serializer.h>

#include <algorithm>
#include <sstream>
#include <stdexcept>

namespace vlmhrl::server {

struct Metrics::Impl {
  std::shared_ptr<prometheus::Registry> registry = std::make_shared<prometheus::Registry>();
  std::unique_ptr<prometheus::Exposer> exposer;
  prometheus::Family<prometheus::Counter>& requests =
      prometheus::BuildCounter()
          .Name("vlmhrl_rpc_requests_total")
          .Help("Finished RPCs by method and status code")
          .Register(*registry);
  prometheus::Family<prometheus::Histogram>& latency =
      prometheus::BuildHistogram()
          .Name("vlmhrl_rpc_latency_seconds")
          .Help("RPC latency by method and status code")
          .Register(*registry);
  prometheus::Gauge& queue_depth = prometheus::BuildGauge()
                                       .Name("vlmhrl_proposal_queue_depth")
                                       .Help("Proposals waiting for a batch worker")
                                       .Register(*registry)
                                       .Add({});
  prometheus::Gauge& active_episodes = prometheus::BuildGauge()
                                           .Name("vlmhrl_active_episodes")
                                           .Help("Episodes seen within the idle timeout")
                                           .Register(*registry)
                                           .Add({});
  prometheus::Counter& reports_stored = prometheus::BuildCounter()
                                            .Name("vlmhrl_reports_stored_total")
                                            .Help("Subgoal reports stored by this process")
                                            .Register(*registry)
                                            .Add({});
  prometheus::Gauge& reports_in_db = prometheus::BuildGauge()
                                         .Name("vlmhrl_reports_in_database")
                                         .Help("Subgoal reports in the database")
                                         .Register(*registry)
                                         .Add({});
  prometheus::Family<prometheus::Counter>& proposals =
      prometheus::BuildCounter()
          .Name("vlmhrl_proposals_total")
          .Help("Answered proposals by whether the per-episode cache served part of them")
          .Register(*registry);
  prometheus::Counter& cache_hits = proposals.Add({{"cache", "hit"}});
  prometheus::Counter& cache_misses = proposals.Add({{"cache", "miss"}});
  // Gauges, not counters: a newly published policy starts its cache (and counts) afresh.
  prometheus::Family<prometheus::Gauge>& cache_entries =
      prometheus::BuildGauge()
          .Name("vlmhrl_policy_cache_entries")
          .Help("Episodes held in the serving policy's per-episode cache")
          .Register(*registry);
  prometheus::Family<prometheus::Gauge>& cache_bytes =
      prometheus::BuildGauge()
          .Name("vlmhrl_policy_cache_bytes")
          .Help("Bytes the serving policy's per-episode cache holds")
          .Register(*registry);
  prometheus::Family<prometheus::Gauge>& cache_events =
      prometheus::BuildGauge()
          .Name("vlmhrl_policy_cache_events")
          .Help(
              "Per-episode cache events since the serving policy was published "
              "(hit, miss, bypassed answers; evicted, expired, recycled, ended entries)")
          .Register(*registry);
  prometheus::Family<prometheus::Gauge>& policy_version =
      prometheus::BuildGauge()
          .Name("vlmhrl_policy_version")
          .Help("Policy version serving each task (\"\" = default)")
          .Register(*registry);
  prometheus::Histogram& batch_size =
      prometheus::BuildHistogram()
          .Name("vlmhrl_proposal_batch_size")
          .Help("Proposals answered per policy call")
          .Register(*registry)
          .Add({}, prometheus::Histogram::BucketBoundaries{1, 2, 4, 8, 16, 32, 64, 128});
  prometheus::Family<prometheus::Gauge>& job_frames =
      prometheus::BuildGauge()
          .Name("vlmhrl_train_job_frames")
          .Help("Frames consumed by each training job")
          .Register(*registry);
  prometheus::Family<prometheus::Gauge>& job_progress =
      prometheus::BuildGauge()
          .Name("vlmhrl_train_job_progress_ratio")
          .Help("Fraction of its frame budget each training job has spent")
          .Register(*registry);
  prometheus::Family<prometheus::Counter>& limits =
      prometheus::BuildCounter()
          .Name("vlmhrl_limit_hits_total")
          .Help("Requests refused because a configured limit was hit")
          .Register(*registry);
};

Metrics::Metrics(const std::string& listen) : impl_(std::make_unique<Impl>()) {
  if (!listen.empty()) {
    try {
      impl_->exposer = std::make_unique<prometheus::Exposer>(listen);
    } catch (const std::exception& e) {
      throw std::runtime_error("metrics_listen " + listen +
                               ": cannot listen (address in use or not of this host): " + e.what());
    }
    impl_->exposer->RegisterCollectable(impl_->registry);
  }
}

Metrics::~Metrics() = default;

void Metrics::observe_rpc(const std::string& method, const std::string& code, double seconds) {
  impl_->requests.Add({{"method", method}, {"code", code}}).Increment();
  impl_->latency
      .Add(
          {{"method", method}, {"code", code}},
          prometheus::Histogram::BucketBoundaries{0.0001, 0.00025, 0.0005, 0.001, 0.002, 0.005,
                                                  0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10})
      .Observe(seconds);
}

void Metrics::set_queue_depth(std::size_t d) {
  impl_->queue_depth.Set(static_cast<double>(d));
}
void Metrics::set_active_episodes(std::size_t n) {
  impl_->active_episodes.Set(static_cast<double>(n));
}
void Metrics::add_reports_stored(std::uint64_t n) {
  impl_->reports_stored.Increment(static_cast<double>(n));
  impl_->reports_in_db.Increment(static_cast<double>(n));  // reports are never deleted
}
void Metrics::set_reports_total(std::uint64_t n) {
  impl_->reports_in_db.Set(static_cast<double>(n));
}
void Metrics::set_policy_version(const std::string& task, std::uint64_t v) {
  impl_->policy_version.Add({{"task", task}}).Set(static_cast<double>(v));
}
void Metrics::set_batch_size(std::size_t n) {
  impl_->batch_size.Observe(static_cast<double>(n));
}
void Metrics::set_job_progress(const std::string& job, std::uint64_t frames, std::uint64_t target) {
  impl_->job_frames.Add({{"job", job}}).Set(static_cast<double>(frames));
  // The last iteration may run past the budget: the fraction spent stops at 1.
  const double ratio =
      target == 0 ? 0.0 : static_cast<double>(frames) / static_cast<double>(target);
  impl_->job_progress.Add({{"job", job}}).Set(std::min(ratio, 1.0));
}
void Metrics::set_policy_cache(const std::string& task, const PolicyCacheStats& st) {
  const std::string t = task.empty() ? "default" : task;
  impl_->cache_entries.Add({{"task", t}}).Set(static_cast<double>(st.entries));
  impl_->cache_bytes.Add({{"task", t}}).Set(static_cast<double>(st.bytes));
  const std::pair<const char*, std::uint64_t> events[] = {
      {"hit", st.hits},        {"miss", st.misses},     {"bypassed", st.bypassed},
      {"evicted", st.evicted}, {"expired", st.expired}, {"recycled", st.recycled},
      {"ended", st.ended}};
  for (const auto& [name, n] : events)
    impl_->cache_events.Add({{"task", t}, {"event", name}}).Set(static_cast<double>(n));
}

void Metrics::observe_proposal(bool cache_hit) {
  (cache_hit ? impl_->cache_hits : impl_->cache_misses).Increment();
}

void Metrics::limit_hit(const std::string& limit) {
  impl_->limits.Add({{"limit", limit}}).Increment();
}

std::string Metrics::scrape() const {
  prometheus::TextSerializer serializer;
  std::ostringstream out;
  serializer.Serialize(out, impl_->registry->Collect());
  return out.str();
}

int Metrics::port() const {
  if (!impl_->exposer) return 0;
  auto ports = impl_->exposer->GetListeningPorts();
  return ports.empty() ? 0 : ports.front();
}

}  // namespace vlmhrl::server
