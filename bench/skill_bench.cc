// vlmhrl-bench-skill: the skill network's costs on this machine (random init, GoToLocalR2):
//   - inference: frames per second of SkillRunner::act (eval-mode forward, argmax) for 16 and
//     64 concurrent episodes sharing one skill, on real observations;
//   - the raw ACModel forward (train mode) and forward + backward at the PPO minibatch shape
//     (32 sequences per step), per frame;
//   - one BabyAI PPO update (16 envs x 40 steps collected, 4 epochs of one 640-frame
//     minibatch with recurrence 20, Table 2) and one imitation (DAgger) update with the
//     defaults of vlmhrl-skills train; frames per second of the whole update.
// Wall time is the median; CPU time (process, all threads) shows the work done when other
// processes share the cores. FLOP rates count the six 3x3 convolutions only (2 * 49 * 1152 *
// 128 per conv and frame forward, twice that backward).
//
//   vlmhrl-bench-skill [--min-time S] [--threads N] [--skip-training]
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <memory>
#include <string>
#include <vector>

#include "vlmhrl/env/env.h"
#include "vlmhrl/env/levels.h"
#include "vlmhrl/model/threads.h"
#include "vlmhrl/skills/library.h"
#include "vlmhrl/skills/trainer.h"

#include "bench_util.h"

namespace {

using vlmhrl::bench::cpu_seconds;

using namespace vlmhrl;
using Clock = std::chrono::steady_clock;

struct Timing {
  double wall = 0.0, cpu = 0.0;
  int runs = 0;
};

template <class F>
Timing time_it(double min_time, F&& fn, int min_runs = 3) {
  fn();  // warm-up
  std::vector<double> walls;
  const double c0 = cpu_seconds();
  const auto start = Clock::now();
  while (static_cast<int>(walls.size()) < min_runs ||
         std::chrono::duration<double>(Clock::now() - start).count() < min_time) {
    const auto t0 = Clock::now();
    fn();
    walls.push_back(std::chrono::duration<double>(Clock::now() - t0).count());
  }
  Timing t;
  t.runs = static_cast<int>(walls.size());
  t.cpu = (cpu_seconds() - c0) / static_cast<double>(walls.size());
  std::sort(walls.begin(), walls.end());
  t.wall = walls[walls.size() / 2];
  return t;
}

constexpr double kConvFlopsPerFrame = 6.0 * 2.0 * 49 * 1152 * 128;

void row(const char* what, double frames, const Timing& t, double flop_factor) {
  std::printf("%-44s %10.1f %10.1f %9.3f %9.3f %8.1f %5d\n", what, frames / t.wall, frames / t.cpu,
              1e3 * t.wall, 1e3 * t.cpu, flop_factor * kConvFlopsPerFrame * frames / t.cpu / 1e9,
              t.runs);
}

}  // namespace

int main(int argc, char** argv) {
  double min_time = 3.0;
  int threads = 1;
  bool training = true;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--min-time" && i + 1 < argc) {
      min_time = std::atof(argv[++i]);
    } else if (a == "--threads" && i + 1 < argc) {
      threads = std::atoi(argv[++i]);
    } else if (a == "--skip-training") {
      training = false;
    } else {
      std::fprintf(stderr,
                   "usage: vlmhrl-bench-skill [--min-time S] [--threads N] [--skip-training]\n");
      return 2;
    }
  }
  model::set_num_threads(threads);
  std::printf("vlmhrl-bench-skill: threads %d, min time %.1f s per row\n", threads, min_time);
  std::printf("%-44s %10s %10s %9s %9s %8s %5s\n", "workload", "frames/s", "fr/cpu-s", "wall ms",
              "cpu ms", "GFLOP/s", "runs");

  // Real observations and missions: first observations of GoToLocalR2 episodes.
  const auto level = env::make_level("GoToLocalR2");
  const int kMaxB = 64;
  std::vector<uint8_t> obs(static_cast<size_t>(kMaxB) * skills::kObsBytes);
  std::vector<std::string> missions(kMaxB);
  for (int i = 0; i < kMaxB; ++i) {
    env::Env e;
    level->reset(e, 1000 + static_cast<uint64_t>(i));
    e.observe(obs.data() + static_cast<size_t>(i) * skills::kObsBytes);
    missions[i] = e.mission();
  }
  auto lib = std::make_shared<skills::SkillLibrary>();
  {
    skills::ACModel net(1);
    skills::Vocab vocab;
    std::vector<int32_t> ids;
    for (const auto& m : missions) vocab.encode(m, ids);
    lib->add(env::Skill::GoTo, net, vocab, skills::SkillInfo{});
  }
  env::Subgoal sg;
  sg.skill = env::Skill::GoTo;
  for (int B : {1, 16, 64}) {
    skills::SkillRunner runner(lib, B);
    std::vector<int> slots(B);
    for (int j = 0; j < B; ++j) {
      slots[j] = j;
      sg.id = j;
      runner.begin_subgoal(j, sg, missions[j]);
    }
    std::vector<int32_t> act(B);
    const Timing t = time_it(min_time, [&] { runner.act(slots, obs.data(), act.data()); });
    const std::string name = "skill inference (SkillRunner::act), batch " + std::to_string(B);
    row(name.c_str(), B, t, 1.0);
  }

  // Raw forward / forward+backward, 32 sequences (the PPO minibatch step).
  {
    skills::ACModel net(2);
    const int B = 32;
    std::vector<uint8_t> o(static_cast<size_t>(B) * skills::kObsBytes);
    for (int j = 0; j < B; ++j) {
      std::memcpy(o.data() + static_cast<size_t>(j) * skills::kObsBytes,
                  obs.data() + static_cast<size_t>(j % kMaxB) * skills::kObsBytes,
                  skills::kObsBytes);
    }
    std::vector<int32_t> instr(static_cast<size_t>(B) * 6, 1), lens(B, 6);
    std::vector<float> mem(static_cast<size_t>(B) * skills::kMemorySize, 0.1f);
    std::vector<float> dlogits(static_cast<size_t>(B) * skills::kNumActions, 0.01f),
        dvalue(B, 0.01f);
    skills::StepInput in;
    in.batch = B;
    in.obs = o.data();
    in.instr = instr.data();
    in.instr_len = lens.data();
    in.instr_max_len = 6;
    in.memory = mem.data();
    skills::StepCache cache;
    const Timing tf = time_it(min_time, [&] { net.forward(in, cache, true); });
    row("ACModel forward (train mode), batch 32", B, tf, 1.0);
    const Timing tb = time_it(min_time, [&] {
      net.forward(in, cache, true);
      net.backward(cache, dlogits.data(), dvalue.data(), nullptr, nullptr);
    });
    row("ACModel forward + backward, batch 32", B, tb, 3.0);
  }

  if (training) {
    // One update = collection (16 x 40 frames) + optimisation; reported per collected frame.
    for (int imitation = 0; imitation < 2; ++imitation) {
      skills::TrainConfig cfg;
      cfg.level = "GoToLocalR2";
      if (imitation) {
        cfg.bc_frames = int64_t{1} << 40;
        cfg.bc_expert_frames = 100000;
        cfg.bc_batch_size = 160;
      }
      skills::ACModel net(3);
      skills::Vocab vocab;
      skills::Trainer trainer(cfg, net, vocab);
      const double frames = cfg.procs * cfg.frames_per_proc;
      // Forwards per collected frame: 1 (collection) + epochs x (forward + backward).
      const int epochs = imitation ? cfg.bc_epochs : cfg.epochs;
      const Timing t = time_it(
          min_time, [&] { trainer.update(); }, 2);
      row(imitation ? "imitation (DAgger) update, 16x40 frames, 1 ep"
                    : "PPO update (Table 2), 16x40 frames, 4 epochs",
          frames, t, 1.0 + 3.0 * epochs);
      if (!imitation) {
        // The collection alone (environments, skill forward at batch 16): an update minus this
        // is its optimisation, 4 epochs of one 640-frame minibatch (the yardstick's row).
        const Timing c = time_it(
            min_time, [&] { trainer.collect_only(false); }, 2);
        row("PPO collection alone, 16x40 frames", frames, c, 1.0);
      }
    }
  }
  return 0;
}
