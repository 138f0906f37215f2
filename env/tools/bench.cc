// vlmhrl-env bench: steps per second (step + observation) and level resets per second, one core.
#include <CLI/CLI.hpp>
#include <chrono>
#include <cstdio>
#include <ctime>
#include <string>

#include "commands.h"
#include "vlmhrl/env/levels.h"

namespace vlmhrl::env::tools {

namespace {
double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}
// Process CPU seconds: on a shared machine this counts only the time we actually ran.
double cpu_seconds() {
  return static_cast<double>(std::clock()) / CLOCKS_PER_SEC;
}
}  // namespace

void register_bench_command(CLI::App& app) {
  struct Opts {
    std::string level = "GoToLocalR2";
    long steps = 20000000;
    long resets = 20000;
  };
  auto opts = std::make_shared<Opts>();
  CLI::App* cmd = app.add_subcommand("bench", "Measure env steps/s and resets/s on one core");
  cmd->add_option("--level", opts->level, "level to run (default GoToLocalR2)");
  cmd->add_option("--steps", opts->steps, "steps to time");
  cmd->add_option("--resets", opts->resets, "resets to time");
  cmd->callback([opts] {
    auto level = make_level(opts->level);
    Env env;
    uint64_t seed = 1;
    level->reset(env, seed);
    // Random actions from our generator; resets when an episode ends (counted in the time).
    Rng act_rng(12345);
    alignas(64) uint8_t obs[kObsSize];
    uint64_t checksum = 0;
    long episodes = 0;
    auto t0 = std::chrono::steady_clock::now();
    const double c0 = cpu_seconds();
    for (long i = 0; i < opts->steps; ++i) {
      const StepResult r = env.step(static_cast<Action>(act_rng.below(kNumActions)));
      env.observe(obs);
      checksum += obs[(i * 7) % kObsSize];
      if (r.done()) {
        level->reset(env, ++seed);
        ++episodes;
      }
    }
    const double ts = seconds_since(t0);
    const double cs = cpu_seconds() - c0;

    auto t1 = std::chrono::steady_clock::now();
    const double c1 = cpu_seconds();
    for (long i = 0; i < opts->resets; ++i) level->reset(env, ++seed);
    const double tr = seconds_since(t1);
    const double cr = cpu_seconds() - c1;

    // Steps alone, on an env that never ends (no mission, huge budget).
    Env free_env = env;
    free_env.clear_mission();
    free_env.set_max_steps(1 << 30);
    free_env.set_step_count(0);
    const double c2 = cpu_seconds();
    for (long i = 0; i < opts->steps; ++i) {
      free_env.step(static_cast<Action>(act_rng.below(3)));
      free_env.observe(obs);
      checksum += obs[(i * 5) % kObsSize];
    }
    const double cf = cpu_seconds() - c2;

    std::printf("level %s\n", opts->level.c_str());
    std::printf(
        "steps/s (step + observe, random actions, resets included): %.0f per CPU second, "
        "%.0f wall (%ld steps, %ld episodes)\n",
        opts->steps / cs, opts->steps / ts, opts->steps, episodes);
    std::printf("steps/s (step + observe, no mission, navigation only): %.0f per CPU second\n",
                opts->steps / cf);
    std::printf("resets/s: %.0f per CPU second, %.0f wall (%ld resets)\n", opts->resets / cr,
                opts->resets / tr, opts->resets);
    // Resets of every registered level.
    for (const std::string& name : level_names()) {
      auto lv = make_level(name);
      const long n = opts->resets / 4;
      const double c3 = cpu_seconds();
      for (long i = 0; i < n; ++i) lv->reset(env, ++seed);
      std::printf("  resets/s %-28s %.0f per CPU second\n", name.c_str(), n / (cpu_seconds() - c3));
    }
    std::fprintf(stderr, "checksum %llu\n", static_cast<unsigned long long>(checksum));
  });
}

}  // namespace vlmhrl::env::tools
