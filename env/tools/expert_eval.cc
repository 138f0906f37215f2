// vlmhrl-env expert-eval: success rate, mean return and mean episode length of the expert
// planner on a level (or every registered level) over consecutive seeds.
#include <CLI/CLI.hpp>
#include <cstdint>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "commands.h"
#include "vlmhrl/env/expert.h"
#include "vlmhrl/env/levels.h"

namespace vlmhrl::env::tools {

void register_expert_eval_command(CLI::App& app) {
  struct Opts {
    std::string level;
    int episodes = 1000;
    std::uint64_t seed = 0;
    std::string knowledge = "full";
  };
  auto opts = std::make_shared<Opts>();
  CLI::App* cmd =
      app.add_subcommand("expert-eval", "Run the expert planner on a level over many seeds");
  cmd->add_option("--level", opts->level, "level name, or 'all' for every registered level")
      ->required();
  cmd->add_option("--episodes", opts->episodes, "episodes (seeds seed .. seed+episodes-1)")
      ->check(CLI::PositiveNumber);
  cmd->add_option("--seed", opts->seed, "first seed (default 0)");
  cmd->add_option("--knowledge", opts->knowledge,
                  "full: knows every object; seen: only cells the agent has seen")
      ->check(CLI::IsMember({"full", "seen"}));
  cmd->callback([opts] {
    std::vector<std::string> names;
    if (opts->level == "all")
      names = level_names();
    else
      names.push_back(opts->level);
    std::vector<std::unique_ptr<Level>> levels;  // unknown names fail before any output
    for (const std::string& name : names) levels.push_back(make_level(name));
    std::printf("%-30s %9s %9s %12s %11s\n", "level", "episodes", "success%", "mean_return",
                "mean_steps");
    for (std::size_t li = 0; li < levels.size(); ++li) {
      const std::string& name = names[li];
      const auto& level = levels[li];
      Expert expert(opts->knowledge == "seen" ? ExpertKnowledge::kSeenCells
                                              : ExpertKnowledge::kFullGrid);
      Env env;
      long successes = 0, steps = 0;
      double total_return = 0.0;
      for (int i = 0; i < opts->episodes; ++i) {
        level->reset(env, opts->seed + static_cast<std::uint64_t>(i));
        const ExpertRun run = run_expert_episode(env, expert);
        successes += run.success ? 1 : 0;
        steps += run.steps;
        total_return += run.episode_return;
      }
      const double n = opts->episodes;
      std::printf("%-30s %9d %9.2f %12.4f %11.2f\n", name.c_str(), opts->episodes,
                  100.0 * static_cast<double>(successes) / n, total_return / n,
                  static_cast<double>(steps) / n);
    }
  });
}

}  // namespace vlmhrl::env::tools
