// vlmhrl train: start a training job and follow its progress.
#include <memory>

#include "command.h"

namespace vlmhrl::client::cli {

Command add_train_command(CLI::App& app) {
  struct Options {
    std::string target, level, skill, source, lm_mode, preset, history, label, init, publish_mode;
    float lr = 0;
    std::uint64_t frames = 0, seed = 0, eval_interval = 0;
    std::uint32_t episodes = 0, minibatch = 0, epochs = 0, budget = 0, eval_episodes = 0;
    bool publish = false, detach = false;
  };
  auto o = std::make_shared<Options>();
  Command c;
  CLI::App* t = c.app = app.add_subcommand("train", "start a training job and follow its progress");
  t->add_option("--target", o->target, "high-level, skill or baseline")->required();
  t->add_option("--level", o->level, "testing level (high-level, baseline)");
  t->add_option("--skill", o->skill, "skill name (skill)");
  t->add_option("--source", o->source, "simulated or reported");
  t->add_option("--lm-mode", o->lm_mode, "random-init, tune-all or frozen-all");
  t->add_option("--lm-preset", o->preset, "small or distilgpt2");
  t->add_option("--history-mode", o->history, "full or abstract");
  t->add_option("--lr", o->lr, "learning rate");
  t->add_option("--frames", o->frames, "frame budget");
  t->add_option("--seed", o->seed, "seed");
  t->add_option("--episodes-per-iteration", o->episodes, "episodes per PPO iteration");
  t->add_option("--minibatch-episodes", o->minibatch, "episodes per minibatch");
  t->add_option("--epochs", o->epochs, "PPO epochs per iteration");
  t->add_option("--skill-budget-steps", o->budget, "steps per subgoal");
  t->add_option("--eval-interval-frames", o->eval_interval, "frames between evaluations");
  t->add_option("--eval-episodes", o->eval_episodes, "episodes per evaluation");
  t->add_option("--init-checkpoint", o->init, "checkpoint to start from");
  t->add_option("--label", o->label, "label shown in job lists");
  t->add_flag("--publish-during-training", o->publish,
              "publish each improved policy as it trains (instead of deciding at the end)");
  t->add_option("--publish", o->publish_mode,
                "at the end: if-better (its evaluation beats the served policy's on the same "
                "episodes; REPORTED jobs always publish), always or never")
      ->default_str("if-better");
  t->add_flag("--detach", o->detach, "print the job and return at once");
  c.run = [o](Client& client, const Context& ctx) {
    v1::TrainRequest req;
    req.set_target(parse_enum<v1::TrainTarget>("--target", "TRAIN_TARGET_", o->target,
                                               &v1::TrainTarget_Parse,
                                               v1::TrainTarget_descriptor()));
    req.set_level(o->level);
    req.set_skill(o->skill);
    if (!o->source.empty()) {
      req.set_source(parse_enum<v1::ExperienceSource>("--source", "EXPERIENCE_SOURCE_", o->source,
                                                      &v1::ExperienceSource_Parse,
                                                      v1::ExperienceSource_descriptor()));
    }
    if (!o->lm_mode.empty()) {
      req.set_lm_mode(parse_enum<v1::LmMode>("--lm-mode", "LM_MODE_", o->lm_mode, &v1::LmMode_Parse,
                                             v1::LmMode_descriptor()));
    }
    if (!o->history.empty()) {
      req.set_history_mode(parse_enum<v1::HistoryMode>("--history-mode", "HISTORY_MODE_",
                                                       o->history, &v1::HistoryMode_Parse,
                                                       v1::HistoryMode_descriptor()));
    }
    req.set_lm_preset(o->preset);
    req.set_lr(o->lr);
    req.set_frames(o->frames);
    req.set_seed(o->seed);
    req.set_episodes_per_iteration(o->episodes);
    req.set_minibatch_episodes(o->minibatch);
    req.set_epochs(o->epochs);
    req.set_skill_budget_steps(o->budget);
    req.set_eval_interval_frames(o->eval_interval);
    req.set_eval_episodes(o->eval_episodes);
    req.set_init_checkpoint(o->init);
    req.set_publish_during_training(o->publish);
    if (!o->publish_mode.empty()) {
      req.set_publish(parse_enum<v1::PublishMode>("--publish", "PUBLISH_MODE_", o->publish_mode,
                                                  &v1::PublishMode_Parse,
                                                  v1::PublishMode_descriptor()));
    }
    req.set_label(o->label);
    v1::TrainJob job;
    const grpc::Status st = client.train(req, &job);
    if (!st.ok()) return fail(ctx.io, st);
    if (o->detach || ctx.json) {
      if (ctx.json) {
        ctx.io.out << to_json(job);
      } else {
        print_job(ctx.io.out, job);
      }
      if (o->detach) return 0;
    } else {
      ctx.io.err << "started " << job.id() << " (Ctrl-C detaches; the job keeps running)\n";
    }
    return follow(client, job.id(), ctx.json, ctx.io);
  };
  return c;
}

}  // namespace vlmhrl::client::cli
