// vlmhrl-bench-hrl: the agent-level high-level policy costs on this machine (random init):
//   - proposals per second through HighLevelAgent::propose (stateless: rebuild the history,
//     encode every image, one forward) and EpisodeCache::propose (incremental: only the last
//     subgoal's tokens and images), on an abstract history of 8 subgoals played with oracle
//     skills on DiscoverHiddenBallBlueBoxR2;
//   - one PPO minibatch update (Algorithm 1: encode the minibatch's images, forward and
//     backward per episode, encode_backward, clip, Adam step) on 4 collected episodes;
//   - rollout collection: primitive steps per second of collect_episode with oracle skills.
// Wall time is the median; CPU time (process, all threads) shows the work done when other
// processes share the cores.
//
//   vlmhrl-bench-hrl [--configs small,distilgpt2] [--min-time S] [--threads N]
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <string>
#include <vector>

#include "vlmhrl/agent/high_level_agent.h"
#include "vlmhrl/agent/ppo.h"
#include "vlmhrl/agent/rollout.h"
#include "vlmhrl/env/levels.h"
#include "vlmhrl/model/threads.h"

namespace {

using namespace vlmhrl;
using Clock = std::chrono::steady_clock;

double cpu_seconds() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

struct Timing {
  double wall = 0.0, cpu = 0.0;
};

template <class F>
Timing time_it(double min_time, F&& fn) {
  fn();  // warm-up
  std::vector<double> walls;
  const double c0 = cpu_seconds();
  const auto start = Clock::now();
  while (walls.size() < 2 ||
         std::chrono::duration<double>(Clock::now() - start).count() < min_time) {
    const auto t0 = Clock::now();
    fn();
    walls.push_back(std::chrono::duration<double>(Clock::now() - t0).count());
  }
  Timing t;
  t.cpu = (cpu_seconds() - c0) / static_cast<double>(walls.size());
  std::sort(walls.begin(), walls.end());
  t.wall = walls[walls.size() / 2];
  return t;
}

std::vector<std::string> split(const std::string& s) {
  std::vector<std::string> out;
  size_t i = 0;
  while (i <= s.size()) {
    const size_t j = std::min(s.find(',', i), s.size());
    if (j > i) out.push_back(s.substr(i, j - i));
    i = j + 1;
  }
  return out;
}

agent::EpisodeView play(const env::Level& level, uint64_t seed, int subgoals) {
  env::Env e;
  level.reset(e, seed);
  agent::EpisodeView v;
  v.goal = e.mission();
  v.initial_observation.resize(agent::kObservationBytes);
  e.observe(v.initial_observation.data());
  agent::OracleSkillExecutor oracle;
  int prev = -1;
  // A schedule that keeps the episode going: the wrong pickups fail or succeed without ending.
  const int schedule[] = {1, 2};
  for (int k = 0; k < subgoals; ++k) {
    const int id = schedule[k % 2];
    agent::SubgoalRun r = agent::run_subgoal(e, level.subgoals()[id], prev, oracle, 16);
    prev = id;
    v.subgoals.push_back({r.text, std::move(r.observations), r.outcome});
    if (r.episode_done) break;
  }
  return v;
}

}  // namespace

int main(int argc, char** argv) {
  std::string configs = "small";
  double min_time = 3.0;
  int threads = 0;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--configs" && i + 1 < argc) {
      configs = argv[++i];
    } else if (a == "--min-time" && i + 1 < argc) {
      min_time = std::atof(argv[++i]);
    } else if (a == "--threads" && i + 1 < argc) {
      threads = std::atoi(argv[++i]);
    } else {
      std::fprintf(stderr,
                   "usage: vlmhrl-bench-hrl [--configs small,distilgpt2] [--min-time S] "
                   "[--threads N]\n");
      return 2;
    }
  }
  if (threads > 0) model::set_num_threads(threads);
  const auto tokenizer =
      std::make_shared<const model::BpeTokenizer>(model::BpeTokenizer::from_default_dir());
  const auto level = env::make_level("DiscoverHiddenBallBlueBoxR2");
  std::vector<std::string> texts;
  for (const auto& sg : level->subgoals()) texts.push_back(sg.text);
  std::printf("threads %d\n", model::num_threads());
  for (const std::string& name : split(configs)) {
    model::FlamingoConfig mc = model::FlamingoConfig::preset(name);
    mc.vision.bn_mode = model::BnMode::kRunningStats;
    if (mc.resampler.num_media_embeds < 17) mc.resampler.num_media_embeds = 33;
    auto policy = std::make_shared<model::FlamingoPolicy>(mc, 1);
    agent::HighLevelAgent hla(policy, tokenizer, texts);
    // The first seed whose episode lasts 8 subgoals (else the longest of 64 seeds).
    agent::EpisodeView v = play(*level, 5, 8);
    for (uint64_t seed = 100; seed < 164 && v.subgoals.size() < 8; ++seed) {
      agent::EpisodeView w = play(*level, seed, 8);
      if (w.subgoals.size() > v.subgoals.size()) v = std::move(w);
    }
    // The 9 proposals of the episode (before subgoal 1, ..., after subgoal 8).
    std::vector<agent::EpisodeView> prefixes;
    for (size_t n = 0; n <= v.subgoals.size(); ++n) {
      prefixes.push_back(v);
      prefixes.back().subgoals.resize(n);
    }
    const double P = static_cast<double>(prefixes.size());
    const Timing stateless = time_it(min_time, [&] {
      for (const auto& p : prefixes) hla.propose(p, agent::HistoryMode::kAbstract, false, 1);
    });
    agent::EpisodeCache cache(hla, agent::HistoryMode::kAbstract);
    const Timing incremental = time_it(min_time, [&] {
      for (const auto& p : prefixes) cache.propose(p, false, 1);  // the first call rebuilds
    });
    const Timing last =
        time_it(min_time, [&] { hla.propose(v, agent::HistoryMode::kAbstract, false, 1); });
    std::printf("%s: params %lld\n", name.c_str(),
                static_cast<long long>(policy->params().num_parameters()));
    std::printf(
        "  propose stateless, %zu-subgoal history (%zu images): %.2f ms wall, %.2f ms cpu\n",
        v.subgoals.size(), 1 + 2 * v.subgoals.size(), last.wall * 1e3, last.cpu * 1e3);
    std::printf(
        "  episode of 9 proposals, stateless:   %.2f ms wall per proposal (%.2f ms cpu) "
        "-> %.0f proposals/s\n",
        stateless.wall * 1e3 / P, stateless.cpu * 1e3 / P, P / stateless.wall);
    std::printf(
        "  episode of 9 proposals, EpisodeCache: %.2f ms wall per proposal (%.2f ms cpu) "
        "-> %.0f proposals/s\n",
        incremental.wall * 1e3 / P, incremental.cpu * 1e3 / P, P / incremental.wall);

    // Rollouts and the update.
    agent::AgentRng rng(3);
    model::Arena arena;
    agent::OracleSkillExecutor oracle;
    agent::RolloutConfig rc;
    std::vector<agent::HrlEpisode> eps;
    int64_t frames = 0;
    const double c0 = cpu_seconds();
    const auto t0 = Clock::now();
    for (uint64_t s = 0; s < 8; ++s) {
      eps.push_back(agent::collect_episode(*policy, *tokenizer, *level, 200 + s, hla.actions(),
                                           oracle, rc, &rng, arena));
      agent::compute_advantages(eps.back(), 0.99f, 0.99f);
      frames += eps.back().frames;
    }
    const double cw = std::chrono::duration<double>(Clock::now() - t0).count();
    const double cc = cpu_seconds() - c0;
    int K = 0, M = 0, T = 0;
    for (int j = 0; j < 4; ++j) {
      K += eps[j].num_subgoals();
      M += static_cast<int>(eps[j].history.media.size());
      T += static_cast<int>(eps[j].history.ids.size());
    }
    std::printf("  collect: %lld frames in %.2f s wall (%.2f s cpu) -> %.0f frames/s wall\n",
                static_cast<long long>(frames), cw, cc, frames / cw);
    model::Adam adam(policy->params(), model::AdamConfig{});
    agent::HrlPpo ppo(*policy, adam, agent::PpoConfig{}, hla.actions().mask());
    std::vector<agent::HrlEpisode*> batch = {&eps[0], &eps[1], &eps[2], &eps[3]};
    const Timing upd = time_it(min_time, [&] { ppo.update_minibatch(batch); });
    std::printf(
        "  update minibatch (4 episodes, %d subgoals, %d tokens, %d images): %.1f ms wall, "
        "%.1f ms cpu\n",
        K, T, M, upd.wall * 1e3, upd.cpu * 1e3);
    std::fflush(stdout);
  }
  return 0;
}
