// The policy of a declared task (a robot team's, from a task file): a Flamingo model of the
// task's preset that reads the task's observations, with one actor output per subgoal.
#pragma once

#include <cstdint>
#include <memory>

#include "vlmhrl/agent/model_api.h"
#include "vlmhrl/server/policy.h"
#include "vlmhrl/server_app/flamingo_policy.h"

namespace vlmhrl::server_app {

// Throws std::invalid_argument when the task is not declared.
agent::FlamingoConfig task_model_config(const server::TaskSpec& task);

// Its fresh (seeded, untrained) policy, stamped `version`: what serves the task until a job
// trained on its robots' reports publishes another.
server::PolicyPtr make_task_policy(const server::TaskSpec& task, std::uint64_t version,
                                   std::shared_ptr<const agent::BpeTokenizer> tokenizer,
                                   EpisodeCacheOptions cache = {});

}  // namespace vlmhrl::server_app
