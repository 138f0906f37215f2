// vlmhrl-train: trains the high-level policy (hrl) and plots learning curves (plot).
//   vlmhrl-train hrl --level DiscoverHiddenBallBlueBoxR2 --lm small --lm-mode random-init
//                    --history abstract --frames 1e6 --seed 1 [--skills oracle|pretrained]
//                    [--out DIR]
//   vlmhrl-train plot --csv a.csv b.csv --baseline c.csv --out curve.png
//   vlmhrl-train sweep docs/results/matrix.json      (the research matrix, resumable)
//   vlmhrl-train report docs/results/matrix          (docs/results/paper-comparison.md)
// Re-running the same hrl command continues from its latest checkpoint.
// `mpirun -np P vlmhrl-train hrl ...` trains one run on P processes (docs/scale-out.md).
#include <CLI/CLI.hpp>
#include <cstdio>
#include <exception>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "sweep.h"
#include "vlmhrl/agent/matrix_report.h"
#include "vlmhrl/agent/plot.h"
#include "vlmhrl/agent/trainer.h"
#include "vlmhrl/base/process_group.h"
#include "vlmhrl/model/threads.h"
#include "vlmhrl/skills/stop_signal.h"

namespace {

using namespace vlmhrl;

model::LmMode parse_lm_mode_flag(const std::string& s) {
  if (s == "random-init" || s == "random_init") return model::LmMode::kRandomInit;
  if (s == "tune-all" || s == "tune_all") return model::LmMode::kTuneAll;
  if (s == "frozen-all" || s == "frozen_all") return model::LmMode::kFrozenAll;
  throw std::invalid_argument("--lm-mode: unknown value \"" + s +
                              "\" (expected random-init, tune-all or frozen-all)");
}

agent::HistoryMode parse_history(const std::string& s) {
  if (s == "abstract") return agent::HistoryMode::kAbstract;
  if (s == "full") return agent::HistoryMode::kFull;
  throw std::invalid_argument("--history: unknown value \"" + s + "\" (expected abstract or full)");
}

int run_hrl(agent::HrlTrainConfig cfg, const std::string& history, const std::string& lm_mode,
            const std::string& style, const std::string& bn, double frames, int threads,
            const std::shared_ptr<base::Communicator>& comm) {
  cfg.rollout.history_mode = parse_history(history);
  cfg.lm_mode = parse_lm_mode_flag(lm_mode);
  if (style == "paper")
    cfg.rollout.history_style = agent::HistoryStyle::kPaper;
  else if (style != "author")
    throw std::invalid_argument("--style: unknown value \"" + style + "\" (author or paper)");
  if (bn == "running")
    cfg.bn_mode = model::BnMode::kRunningStats;
  else if (bn == "batch")
    cfg.bn_mode = model::BnMode::kBatchStats;
  else
    throw std::invalid_argument("--bn: unknown value \"" + bn + "\" (running or batch)");
  cfg.frames = static_cast<int64_t>(frames);
  if (threads > 0) model::set_num_threads(threads);
  if (cfg.out_dir.empty())
    cfg.out_dir = "out/hrl-" + cfg.level + "-" + cfg.lm_preset + "-" + lm_mode + "-" + history +
                  "-" + cfg.skills + (cfg.observations == model::VisionInput::kRgb ? "-rgb" : "") +
                  "-s" + std::to_string(cfg.seed);
  cfg.comm = comm;
  agent::HrlTrainer trainer(cfg);
  const bool root = comm->is_root();
  const std::string procs = comm->size() > 1 ? ", " + comm->describe() : "";
  if (trainer.resume()) {
    if (root)
      std::fprintf(stderr, "[hrl] resumed %s at iteration %lld, %lld frames%s\n",
                   cfg.out_dir.c_str(), static_cast<long long>(trainer.iterations()),
                   static_cast<long long>(trainer.frames()), procs.c_str());
  } else if (root) {
    std::fprintf(stderr, "[hrl] new run in %s (%lld parameters, %s skills%s)\n",
                 cfg.out_dir.c_str(),
                 static_cast<long long>(trainer.policy().params().num_parameters()),
                 cfg.skills.c_str(), procs.c_str());
  }
  // SIGTERM or SIGINT: the run checkpoints after the current iteration and exits 0.
  const agent::EvalStats e = trainer.run(skills::stop_on_signals());
  if (root)
    std::printf("frames %lld return_mean %.4f return_std %.4f success_rate %.4f\n",
                static_cast<long long>(trainer.frames()), e.return_mean, e.return_std,
                e.success_rate);
  return 0;
}

int run_plot(const std::vector<std::string>& csvs, const std::vector<std::string>& baselines,
             const std::string& out, const std::string& column, const std::string& label,
             const std::string& baseline_label, const std::string& title, int points) {
  std::vector<agent::PlotSeries> series;
  const auto add = [&](const std::vector<std::string>& files, const std::string& name) {
    if (files.empty()) return;
    std::vector<agent::Polyline> curves;
    for (const auto& f : files) curves.push_back(agent::read_csv_polyline(f, "frames", column));
    series.push_back({name, agent::average_of_polylines(curves, points)});
  };
  add(csvs, label);
  add(baselines, baseline_label);
  // The trainers' CSV columns in words.
  const std::map<std::string, std::string> words = {
      {"return_mean", "greedy evaluation return (mean over its episodes)"},
      {"success_rate", "greedy evaluation success rate"},
      {"train_return", "sampled training return"},
      {"train_success", "sampled training success rate"},
      {"entropy", "policy entropy"},
      {"fps", "training frames per second"}};
  const auto it = words.find(column);
  agent::plot_curves_png(out, series, title, "frames (primitive steps)",
                         it == words.end() ? column : it->second);
  std::printf("%s\n", out.c_str());
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  // Under mpirun every process runs this program; `hrl` then trains one run data-parallel.
  const std::shared_ptr<base::Communicator> comm = base::process_group(&argc, &argv);
  CLI::App app{"vlmhrl-train: high-level policy training and learning curves"};
  app.require_subcommand(1);

  agent::HrlTrainConfig cfg;
  std::string history = "abstract", lm_mode = "random-init", style = "author", bn = "running",
              observations = "symbolic";
  std::string out_dir;
  double frames = 1e6;
  int threads = 0;
  CLI::App* hrl = app.add_subcommand("hrl", "train the high-level policy with PPO (Algorithm 1)");
  hrl->add_option("--level", cfg.level, "testing level")->capture_default_str();
  hrl->add_option("--lm", cfg.lm_preset, "model preset: small | distilgpt2")->capture_default_str();
  hrl->add_option("--lm-mode", lm_mode, "random-init | tune-all | frozen-all")
      ->capture_default_str();
  hrl->add_option("--lm-checkpoint", cfg.lm_checkpoint, "GPT-2 safetensors for tune/frozen");
  hrl->add_option("--history", history, "abstract | full")->capture_default_str();
  hrl->add_option("--style", style, "history text style: author | paper")->capture_default_str();
  hrl->add_option("--frames", frames, "primitive-step budget")->capture_default_str();
  hrl->add_option("--seed", cfg.seed, "run seed")->capture_default_str();
  hrl->add_option("--skills", cfg.skills,
                  "oracle (privileged expert: upper bound, not the paper) | pretrained")
      ->capture_default_str();
  hrl->add_option("--skills-dir", cfg.skills_dir, "pretrained skill checkpoints");
  hrl->add_option("--out", out_dir, "output folder (default out/hrl-<level>-...-s<seed>)");
  hrl->add_option("--lr", cfg.lr, "Adam learning rate (fixed)")->capture_default_str();
  hrl->add_option("--episodes", cfg.episodes_per_iteration, "N episodes per iteration")
      ->capture_default_str();
  hrl->add_option("--minibatch", cfg.ppo.minibatch_episodes, "M episodes per minibatch")
      ->capture_default_str();
  hrl->add_option("--epochs", cfg.ppo.epochs, "K PPO epochs")->capture_default_str();
  hrl->add_option("--budget", cfg.rollout.skill_budget, "primitive steps per subgoal")
      ->capture_default_str();
  hrl->add_option("--entropy-coef", cfg.ppo.loss.entropy_coef)->capture_default_str();
  hrl->add_option("--clip-eps", cfg.ppo.loss.clip_eps)->capture_default_str();
  hrl->add_option("--reward-scale", cfg.rollout.reward_scale,
                  "training reward = scale x env reward (the paper's 20)")
      ->capture_default_str();
  hrl->add_option("--value-coef", cfg.ppo.loss.value_coef, "c_V of Eq. 1")->capture_default_str();
  hrl->add_flag("--normalize-advantages", cfg.ppo.normalize_advantages,
                "standardise each minibatch's advantages (a stability remedy; not the paper's)");
  hrl->add_option("--bn", bn, "BatchNorm: running (our default) | batch (the authors')")
      ->capture_default_str();
  hrl->add_option("--observations", observations,
                  "what the policy sees: symbolic (the 7x7x3 views) | rgb (the views rendered "
                  "as --rgb-size images; the skills still read the symbolic views)")
      ->capture_default_str()
      ->check(CLI::IsMember({"symbolic", "rgb"}));
  hrl->add_option("--rgb-size", cfg.rgb_size, "side of the RGB images (a multiple of 7)")
      ->capture_default_str();
  hrl->add_option("--max-media", cfg.max_media,
                  "images a history may hold (0: the preset's; small 129, distilgpt2 16)")
      ->capture_default_str();
  hrl->add_option("--eval-interval", cfg.eval_interval_frames, "frames between evaluations")
      ->capture_default_str();
  hrl->add_option("--eval-episodes", cfg.eval_episodes, "greedy episodes per evaluation")
      ->capture_default_str();
  hrl->add_option("--checkpoint-seconds", cfg.checkpoint_seconds)->capture_default_str();
  hrl->add_option("--threads", threads, "engine threads (0: default)");

  std::vector<std::string> csvs, baselines;
  std::string plot_out = "curve.png", column = "return_mean", label = "VLM-HRL",
              baseline_label = "baseline", title = "learning curve";
  int points = 200;
  CLI::App* plot = app.add_subcommand("plot", "merge seeds (Average-of-Polylines) into a PNG");
  plot->add_option("--csv", csvs, "CSV logs of the runs (one per seed)")->required();
  plot->add_option("--baseline", baselines, "CSV logs of the baseline runs");
  plot->add_option("--out", plot_out, "PNG to write")->capture_default_str();
  plot->add_option("--column", column, "y column")->capture_default_str();
  plot->add_option("--label", label)->capture_default_str();
  plot->add_option("--baseline-label", baseline_label)->capture_default_str();
  plot->add_option("--title", title)->capture_default_str();
  plot->add_option("--points", points, "grid points")->capture_default_str();

  agent::SweepOptions sweep_opts;
  CLI::App* sweep = app.add_subcommand("sweep", "run a research matrix's cells as resumable jobs");
  sweep->add_option("matrix", sweep_opts.matrix_file, "matrix JSON (docs/results/matrix.json)")
      ->required();
  sweep->add_option("--jobs", sweep_opts.jobs, "runs at a time (0: one per core)")
      ->capture_default_str();
  sweep->add_option("--nice", sweep_opts.nice, "niceness of the runs")->capture_default_str();
  sweep->add_option("--only", sweep_opts.only,
                    "only cells whose <level>/<config>/s<seed> has this");
  sweep->add_option("--bin-dir", sweep_opts.bin_dir,
                    "folder of vlmhrl-train and vlmhrl-baseline (default: this program's)");
  sweep->add_option("--poll-seconds", sweep_opts.poll_seconds, "results copy interval")
      ->capture_default_str();
  sweep->add_option("--cell", sweep_opts.cell, "only the cell with exactly this key");
  sweep->add_flag("--dry-run", sweep_opts.dry_run, "list the cells, their state and commands");
  sweep->add_option("--slurm", sweep_opts.slurm_script,
                    "write a Slurm array script (one task per cell not done) instead of running");
  sweep->add_option("--slurm-time", sweep_opts.slurm_time, "time limit of each Slurm task")
      ->capture_default_str();
  sweep
      ->add_option("--mpi-processes", sweep_opts.mpi_processes,
                   "MPI processes per HRL cell (mpiexec -np P; baseline cells run on one)")
      ->capture_default_str();
  sweep->add_option("--mpi-hostfile", sweep_opts.mpi_hostfile, "mpiexec --hostfile for HRL cells");
  sweep->add_option("--mpiexec", sweep_opts.mpiexec, "the MPI launcher")->capture_default_str();

  agent::ReportOptions report_opts;
  CLI::App* report = app.add_subcommand(
      "report", "write the paper comparison (markdown and figures) from a matrix's results");
  report->add_option("results", report_opts.results_dir, "results folder")->capture_default_str();
  report->add_option("--out", report_opts.out_md, "markdown file to write")->capture_default_str();
  report->add_option("--paper-values", report_opts.paper_values,
                     "the paper's values with their sources (default: paper-values.json beside "
                     "the results folder)");
  report->add_option("--points", report_opts.points, "Average-of-Polylines grid points")
      ->capture_default_str();

  CLI11_PARSE(app, argc, argv);
  try {
    if (*hrl) {
      cfg.out_dir = out_dir;
      cfg.observations = model::parse_vision_input(observations);
      return run_hrl(cfg, history, lm_mode, style, bn, frames, threads, comm);
    }
    if (*sweep) return agent::run_sweep(sweep_opts);
    if (*report) {
      for (const auto& f : agent::write_matrix_report(report_opts)) std::printf("%s\n", f.c_str());
      std::printf("%s\n", report_opts.out_md.c_str());
      return 0;
    }
    if (*plot)
      return run_plot(csvs, baselines, plot_out, column, label, baseline_label, title, points);
  } catch (const std::exception& e) {
    return base::fail(*comm, "vlmhrl-train", e);
  }
  return 1;
}
