#include "vlmhrl/agent/inspect.h"

#include <stdexcept>
#include <string>
#include <vector>

#include "vlmhrl/agent/high_level_agent.h"
#include "vlmhrl/agent/history_json.h"
#include "vlmhrl/env/levels.h"
#include "vlmhrl/env/subgoals.h"

namespace vlmhrl::agent {

namespace {

// The texts of a vocabulary with exactly `outputs` entries, or none.
std::vector<std::string> vocabulary_texts(int outputs) {
  std::vector<std::string> texts;
  for (const auto* v : {&env::six_skill_vocabulary(), &env::seven_skill_vocabulary()}) {
    if (static_cast<int>(v->size()) != outputs) continue;
    for (const env::Subgoal& s : *v) texts.push_back(s.text);
  }
  return texts;
}

}  // namespace

nlohmann::json flamingo_forward_json(std::shared_ptr<const model::FlamingoPolicy> policy,
                                     std::shared_ptr<const model::BpeTokenizer> tokenizer,
                                     const nlohmann::json& input, HistoryMode default_mode) {
  if (policy->config().image_bytes() != kObservationBytes)
    throw std::invalid_argument(
        "the policy reads " + std::to_string(policy->config().vision.rgb_size) + "x" +
        std::to_string(policy->config().vision.rgb_size) +
        " RGB images; history JSON carries symbolic views (serve it and send images)");
  const JsonHistory h = history_from_json(input);
  const int A = policy->config().heads.num_actions;
  const std::vector<std::string> vocabulary = vocabulary_texts(A);
  std::vector<std::string> set = h.custom_set;
  if (!h.task_name.empty()) {
    set.clear();
    for (const env::Subgoal& s : env::make_level(h.task_name)->subgoals()) set.push_back(s.text);
  }
  if (set.empty()) set = vocabulary;
  if (set.empty())
    throw std::invalid_argument("history JSON: task: the actor's " + std::to_string(A) +
                                " outputs are no known vocabulary; name the subgoal set");
  const HighLevelAgent agent(std::move(policy), std::move(tokenizer), set);
  const HistoryMode mode = h.mode.value_or(default_mode);
  model::Arena arena;
  TokenizedHistory tokens;
  const model::FlamingoOutputs out = agent.forward(h.episode.view(), mode, arena, &tokens);
  nlohmann::json j;
  j["history_mode"] = mode == HistoryMode::kFull ? "full" : "abstract";
  j["tokens"] = tokens.ids.size();
  j["images"] = tokens.media.size();
  if (!vocabulary.empty()) j["subgoals"] = vocabulary;
  j["logits"] = std::vector<float>(out.logits.data, out.logits.data + A);
  j["log_probs"] = std::vector<float>(out.logp.data, out.logp.data + A);
  j["value"] = out.value.data[0];
  return j;
}

}  // namespace vlmhrl::agent
