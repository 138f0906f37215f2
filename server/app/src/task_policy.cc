#include "vlmhrl/server_app/task_policy.h"

#include <stdexcept>
#include <string>

#include "vlmhrl/agent/trainer.h"

namespace vlmhrl::server_app {

agent::FlamingoConfig task_model_config(const server::TaskSpec& task) {
  if (!task.declared()) {
    throw std::invalid_argument("task " + task.name + " is not declared (no model of its own)");
  }
  const server::TaskModelSpec& m = *task.own_model;
  agent::HrlTrainConfig c;
  c.lm_preset = m.preset;
  c.observations = m.rgb ? agent::VisionInput::kRgb : agent::VisionInput::kSymbolic;
  c.rgb_size = static_cast<int>(m.image_size);
  const auto outputs = static_cast<int>(task.subgoals.size());
  c.customize_model = [outputs](agent::FlamingoConfig& mc) { mc.heads.num_actions = outputs; };
  return agent::hrl_model_config(c);
}

server::PolicyPtr make_task_policy(const server::TaskSpec& task, std::uint64_t version,
                                   std::shared_ptr<const agent::BpeTokenizer> tokenizer,
                                   EpisodeCacheOptions cache) {
  std::shared_ptr<const agent::FlamingoPolicy> model(
      agent::FlamingoPolicy::create(task_model_config(task), "", task.own_model->seed));
  return std::make_shared<FlamingoSubgoalPolicy>(
      std::move(model), std::move(tokenizer), version, task.own_model->preset,
      "task " + task.name + ", untrained, seed " + std::to_string(task.own_model->seed),
      std::move(cache));
}

}  // namespace vlmhrl::server_app
