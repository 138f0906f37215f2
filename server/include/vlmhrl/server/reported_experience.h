// ReportedExperience over the Store: the finished, training-enabled episodes agents reported,
// parsed back from the stored requests and checked again against their task.
#pragma once

#include "vlmhrl/server/convert.h"
#include "vlmhrl/server/store.h"
#include "vlmhrl/server/task_registry.h"
#include "vlmhrl/server/training.h"

namespace vlmhrl::server {

class StoreExperience final : public ReportedExperience {
 public:
  StoreExperience(const Store& store, const TaskRegistry& registry, ValidationLimits limits,
                  HistoryMode default_mode)
      : store_(store), registry_(registry), limits_(limits), default_mode_(default_mode) {}

  std::vector<ReportedEpisode> finished_since(const std::string& task_name,
                                              std::int64_t since_unix_ms,
                                              std::size_t limit) const override;

 private:
  const Store& store_;
  const TaskRegistry& registry_;
  ValidationLimits limits_;
  HistoryMode default_mode_;
};

}  // namespace vlmhrl::server
