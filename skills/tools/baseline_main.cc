// vlmhrl-baseline: the paper's primitive-action baseline, the skill network trained with
// BabyAI PPO directly on a testing level; one CSV row per evaluation.
//   vlmhrl-baseline train --level DiscoverHiddenBallBlueBoxR2 --frames 1e6 --seed 1
// `mpirun -np P vlmhrl-baseline train ...` trains one run on P processes (docs/scale-out.md).
#include <CLI/CLI.hpp>
#include <cstdio>
#include <exception>
#include <memory>
#include <string>

#include "vlmhrl/base/process_group.h"
#include "vlmhrl/model/threads.h"
#include "vlmhrl/skills/stop_signal.h"
#include "vlmhrl/skills/train_loop.h"

using namespace vlmhrl;

int main(int argc, char** argv) {
  // Under mpirun every process runs this program and trains the one job data-parallel.
  const std::shared_ptr<base::Communicator> comm = base::process_group(&argc, &argv);
  CLI::App app{"vlmhrl-baseline: PPO on primitive actions (the paper's baseline)"};
  app.require_subcommand(1);
  int threads = 0;
  app.add_option("--threads", threads, "worker threads (default: VLMHRL_THREADS or 2)");
  auto* train = app.add_subcommand("train", "PPO on a level; resumable; writes eval.csv");
  skills::TrainJob job;
  double frames = 1e6;
  std::string out_dir;
  train->add_option("--level", job.config.level, "level")->required();
  train->add_option("--frames", frames, "frame budget");
  train->add_option("--seed", job.config.seed, "seed");
  train->add_option("--out", out_dir, "output folder (default out/baseline/<level>-s<seed>)");
  train->add_option("--eval-every", job.eval_every, "updates between evaluations")->default_val(16);
  train->add_option("--eval-episodes", job.eval_episodes, "episodes per evaluation")
      ->default_val(100);
  job.eval_gate = 0.0;       // a regular curve: evaluate at every slot
  job.eval_at_start = true;  // ... starting from the untrained network at frame 0
  train->add_option("--eval-gate", job.eval_gate,
                    "training success needed before a periodic evaluation (0: always)");
  train->add_option("--procs", job.config.procs, "parallel environments");
  train->add_option("--lr", job.config.lr, "Adam learning rate");
  CLI11_PARSE(app, argc, argv);
  try {
    if (threads > 0) model::set_num_threads(threads);
    job.name = "baseline-" + job.config.level + "-s" + std::to_string(job.config.seed);
    job.frames = static_cast<int64_t>(frames);
    job.out_dir = out_dir.empty()
                      ? "out/baseline/" + job.config.level + "-s" + std::to_string(job.config.seed)
                      : out_dir;
    job.cancel = skills::stop_on_signals();
    job.comm = comm;
    skills::run_training(job);  // a signal stops it with its state saved: rerun to resume
    return 0;
  } catch (const std::exception& e) {
    return base::fail(*comm, "vlmhrl-baseline", e);
  }
}
