// vlmhrl-skills: train and evaluate the skill networks.
//   vlmhrl-skills train --skill GoTo [--frames N] [--bc-frames N] [--out DIR] ...
//   vlmhrl-skills eval --skill GoTo [--weights FILE] [--episodes 1000]
//   vlmhrl-skills forward --weights FILE --input FILE.json
#include <CLI/CLI.hpp>
#include <cstdio>
#include <exception>
#include <memory>
#include <string>

#include "forward_command.h"
#include "vlmhrl/base/process_group.h"
#include "vlmhrl/model/threads.h"
#include "vlmhrl/skills/checkpoint.h"
#include "vlmhrl/skills/evaluate.h"
#include "vlmhrl/skills/skill_levels.h"
#include "vlmhrl/skills/stop_signal.h"
#include "vlmhrl/skills/train_loop.h"
#include "vlmhrl/skills/trainer.h"

using namespace vlmhrl;

int main(int argc, char** argv) {
  // Under mpirun every process runs this program; `train` then trains one skill data-parallel.
  const std::shared_ptr<base::Communicator> comm = base::process_group(&argc, &argv);
  CLI::App app{"vlmhrl-skills: BabyAI ACModel skills (training, evaluation)"};
  app.require_subcommand(1);
  int threads = 0;
  app.add_option("--threads", threads, "worker threads (default: VLMHRL_THREADS or 2)");

  auto* train = app.add_subcommand("train", "imitation warm start, then PPO; resumable");
  std::string skill_name;
  double frames = 1e6, bc_frames = 1e6;
  std::string out_dir;
  skills::TrainJob job;
  job.eval_every = 25;
  job.eval_episodes = 100;
  train->add_option("--skill", skill_name, "GoTo, Pickup, DropNextTo, OpenBox, OpenDoor, PassDoor")
      ->required();
  train->add_option("--frames", frames, "total frame budget (imitation included)");
  train->add_option("--bc-frames", bc_frames, "frames of imitation (DAgger) before PPO");
  train->add_option("--bc-expert-frames", job.config.bc_expert_frames,
                    "frames over which the expert's share of acting decays to 0 (0: bc/4)");
  train->add_option("--bc-expert-floor", job.config.bc_expert_floor,
                    "the expert's share of acting never decays below this (0 to 1)");
  train->add_option("--bc-lr", job.config.bc_lr, "Adam learning rate during imitation");
  train->add_option("--bc-epochs", job.config.bc_epochs, "epochs per update during imitation");
  train->add_option("--bc-batch-size", job.config.bc_batch_size,
                    "frames per minibatch during imitation");
  bool critic_shared = false;
  train->add_flag("--bc-critic-shared", critic_shared,
                  "during imitation let the value loss train the shared trunk too");
  bool bc_greedy = false, bc_sample = false;
  train->add_flag("--bc-greedy", bc_greedy,
                  "during imitation the learner drives with its argmax action (default: sample)");
  train->add_flag("--bc-sample", bc_sample, "during imitation the learner samples (default)");
  std::string bc_expert = "seen";
  train
      ->add_option("--bc-expert", bc_expert,
                   "what the imitation expert knows: seen (cells seen so far) or full (grid)")
      ->check(CLI::IsMember({"seen", "full"}));
  train->add_option("--bc-value-coef", job.config.bc_value_coef,
                    "value-loss weight during imitation");
  train->add_option("--init", job.init_weights,
                    "warm start from this checkpoint's weights and vocabulary (fresh jobs only)");
  train->add_option("--eval-gate", job.eval_gate,
                    "training success needed before a periodic evaluation");
  train->add_option("--lr", job.config.lr, "Adam learning rate during PPO");
  train->add_option("--entropy-coef", job.config.entropy_coef,
                    "entropy bonus during PPO (Table 2: 0.01)");
  train->add_option("--procs", job.config.procs, "parallel environments");
  train->add_option("--frames-per-proc", job.config.frames_per_proc, "steps per env per update");
  train->add_option("--recurrence", job.config.recurrence, "BPTT length");
  train->add_option("--batch-size", job.config.batch_size, "frames per minibatch");
  train->add_option("--epochs", job.config.epochs, "epochs per update");
  train->add_option("--seed", job.config.seed, "seed");
  train->add_option("--out", out_dir, "output folder (default out/skills/<skill>)");
  train->add_option("--eval-every", job.eval_every, "updates between evaluations");
  train->add_option("--eval-episodes", job.eval_episodes, "episodes per periodic evaluation");
  train->add_option("--target", job.target_success, "stop once success reaches this (0: never)")
      ->default_val(0.96);
  train->add_option("--confirm-episodes", job.confirm_episodes, "episodes of the stop check");
  train->add_option("--checkpoint-seconds", job.checkpoint_seconds, "seconds between checkpoints");

  auto* ev = app.add_subcommand("eval", "success rate and mean return in eval mode (argmax)");
  std::string weights, level;
  int episodes = 1000, batch = 64;
  uint64_t eval_seed = 7;
  ev->add_option("--skill", skill_name, "skill (its basic level and default weights)")->required();
  ev->add_option("--weights", weights,
                 "checkpoint (default skills/pretrained/<skill>.safetensors)");
  ev->add_option("--level", level, "level (default: the skill's basic level)");
  ev->add_option("--episodes", episodes, "episodes");
  ev->add_option("--batch", batch, "concurrent episodes");
  ev->add_option("--seed", eval_seed, "evaluation seed");
  bool eval_sample = false, eval_batch_stats = false;
  ev->add_flag("--sample", eval_sample, "diagnostic: sample actions instead of argmax");
  ev->add_flag("--batch-stats", eval_batch_stats,
               "diagnostic: BatchNorm on batch statistics (train mode) instead of running ones");
  std::string save_to;
  ev->add_option("--save-to", save_to,
                 "write the weights with this evaluation recorded in the metadata (the file "
                 "to ship as skills/pretrained/<Skill>.safetensors)");

  auto* probe = app.add_subcommand(
      "probe", "imitation diagnostics: expert-driven batches, held-out accuracy, refits");
  int probe_rounds = 1, probe_epochs = 50;
  skills::TrainConfig pcfg;
  pcfg.bc_lr = 1e-4;
  probe->add_option("--skill", skill_name, "skill")->required();
  probe->add_option("--procs", pcfg.procs, "parallel environments (frames = procs x 40)");
  probe->add_option("--rounds", probe_rounds, "fresh batches");
  probe->add_option("--epochs", probe_epochs, "refits per batch");
  probe->add_option("--bc-lr", pcfg.bc_lr, "Adam learning rate");
  probe->add_option("--bc-batch-size", pcfg.bc_batch_size, "frames per minibatch");
  probe->add_option("--seed", pcfg.seed, "seed");
  probe->add_flag("--bc-critic-shared", critic_shared, "value loss trains the trunk too");
  probe->add_option("--bc-value-coef", pcfg.bc_value_coef, "value-loss weight during imitation");

  skills::tools::ForwardOptions forward_options;
  CLI::App* forward = skills::tools::add_forward_command(app, forward_options);

  CLI11_PARSE(app, argc, argv);
  if (threads > 0) model::set_num_threads(threads);
  if (*forward) return skills::tools::run_forward(forward_options);
  try {
    const env::Skill skill = skills::parse_skill_or_throw(skill_name);
    const std::string sname(env::skill_name(skill));
    if (*train) {
      job.name = sname;
      job.skill = sname;
      job.config.level = std::string(skills::basic_level(skill));
      job.frames = static_cast<int64_t>(frames);
      job.config.bc_frames = static_cast<int64_t>(bc_frames);
      job.config.bc_critic_detached = !critic_shared;
      job.config.bc_greedy = bc_greedy && !bc_sample;
      job.config.bc_expert_seen_cells = bc_expert == "seen";
      job.out_dir = out_dir.empty() ? "out/skills/" + sname : out_dir;
      job.cancel = skills::stop_on_signals();
      job.comm = comm;
      skills::run_training(job);  // a signal stops it with its state saved: rerun to resume
      return 0;
    }
    if (*probe) {
      pcfg.level = std::string(skills::basic_level(skill));
      pcfg.bc_critic_detached = !critic_shared;
      pcfg.bc_frames = int64_t{1} << 40;         // imitation throughout
      pcfg.bc_expert_frames = int64_t{1} << 40;  // beta = 1: the expert drives
      skills::ACModel net(pcfg.seed);
      skills::Vocab vocab;
      skills::Trainer tr(pcfg, net, vocab);
      for (int r = 0; r < probe_rounds; ++r) {
        tr.collect_only(true);
        const auto own = tr.measure_imitation(false), other = tr.measure_imitation(true);
        std::printf(
            "round %d held-out: ce %.4f acc %.4f | swapped instructions: ce %.4f acc %.4f\n", r,
            own.bc_loss, own.bc_accuracy, other.bc_loss, other.bc_accuracy);
        for (int e = 0; e < probe_epochs; ++e) {
          const auto st = tr.refit();
          if (e % 10 == 9 || e + 1 == probe_epochs)
            std::printf("round %d epoch %d: train ce %.4f acc %.4f\n", r, e + 1, st.bc_loss,
                        st.bc_accuracy);
        }
        const auto fit = tr.measure_imitation(false), fsw = tr.measure_imitation(true);
        std::printf("round %d fitted batch: ce %.4f acc %.4f | swapped: ce %.4f acc %.4f\n", r,
                    fit.bc_loss, fit.bc_accuracy, fsw.bc_loss, fsw.bc_accuracy);
        std::fflush(stdout);
      }
      return 0;
    }
    if (*ev) {
      if (weights.empty())
        weights = std::string(VLMHRL_SKILLS_PRETRAINED) + "/" + sname + ".safetensors";
      if (level.empty()) level = std::string(skills::basic_level(skill));
      skills::ACModel net;
      skills::Vocab vocab;
      skills::Metadata meta = skills::load_checkpoint(weights, net, vocab);
      const auto r = skills::evaluate(net, vocab, level, episodes, eval_seed, batch, eval_sample,
                                      eval_batch_stats);
      std::printf(
          "skill %s level %s episodes %d success_rate %.4f return_mean %.4f return_std %.4f "
          "steps_mean %.2f failed_at_step_limit %d failed_early %d\n",
          sname.c_str(), level.c_str(), r.episodes, r.success_rate, r.return_mean, r.return_std,
          r.steps_mean, r.failed_at_step_limit, r.failed_early);
      if (!save_to.empty()) {
        for (const char* k : {"format", "config", "vocab", "adam_steps"}) meta.erase(k);
        meta["skill"] = sname;
        meta["eval_level"] = level;
        meta["eval_success"] = std::to_string(r.success_rate);
        meta["eval_return"] = std::to_string(r.return_mean);
        meta["eval_episodes"] = std::to_string(r.episodes);
        meta["eval_seed"] = std::to_string(eval_seed);
        skills::save_checkpoint(save_to, net, vocab, meta);
        std::printf("wrote %s\n", save_to.c_str());
      }
      return 0;
    }
  } catch (const std::exception& e) {
    return base::fail(*comm, "vlmhrl-skills", e);
  }
  return 0;
}
