// vlmhrl propose: ask for the next subgoal of an episode.
#include <iomanip>
#include <memory>

#include "command.h"

namespace vlmhrl::client::cli {

Command add_propose_command(CLI::App& app) {
  struct Options {
    std::string request, task, episode, run, goal, obs, level;
    std::uint64_t seed = 0, level_seed = 1;
    bool greedy = false;
  };
  auto o = std::make_shared<Options>();
  Command c;
  c.app = app.add_subcommand("propose", "ask for the next subgoal of an episode");
  c.app->add_option("--request", o->request, "ProposeSubgoalRequest as JSON file ('-' stdin)");
  c.app->add_option("--task", o->task, "task name (overrides the request's)");
  c.app->add_option("--episode", o->episode, "episode id");
  c.app->add_option("--run", o->run, "run id (default: random)");
  c.app->add_option("--goal", o->goal, "mission text (without --request)");
  c.app->add_option("--obs-hex", o->obs, "initial symbolic observation, 147 bytes as hex");
  c.app->add_option("--level", o->level,
                    "start a simulated episode of this level: its mission and first observation "
                    "(the task defaults to the level's name)");
  c.app->add_option("--level-seed", o->level_seed, "seed of the --level episode")
      ->capture_default_str();
  c.app->add_option("--seed", o->seed, "sampling seed (0: derived by the server)")
      ->capture_default_str();
  c.app->add_flag("--greedy", o->greedy, "most probable subgoal");
  c.run = [o](Client& client, const Context& ctx) {
    v1::ProposeSubgoalRequest req;
    if (!o->request.empty()) {
      read_json(o->request, &req);
    } else if (!o->level.empty()) {
      if (!ctx.levels) throw std::invalid_argument("--level: this build has no environment");
      const LevelStart start = ctx.levels(o->level, o->level_seed);
      req.mutable_history()->set_goal(start.goal);
      req.mutable_history()->mutable_initial_observation()->mutable_symbolic()->set_grid(
          start.grid);
      if (o->task.empty()) req.mutable_task()->set_name(o->level);
    } else {
      if (o->task.empty() || o->goal.empty() || o->obs.empty()) {
        throw std::invalid_argument(
            "propose: give --level, --request, or --task with --goal and --obs-hex");
      }
      req.mutable_history()->set_goal(o->goal);
      req.mutable_history()->mutable_initial_observation()->mutable_symbolic()->set_grid(
          hex_decode(o->obs));
    }
    if (!o->task.empty()) req.mutable_task()->set_name(o->task);
    if (!o->episode.empty()) req.set_episode_id(o->episode);
    if (!o->run.empty()) req.set_run_id(o->run);
    if (req.run_id().empty()) req.set_run_id(random_run_id());
    if (req.episode_id().empty()) req.set_episode_id("cli-episode");
    if (o->seed != 0) req.set_seed(o->seed);
    if (o->greedy) req.set_greedy(true);
    if (req.subgoal_seq() == 0)
      req.set_subgoal_seq(static_cast<std::uint32_t>(req.history().subgoals_size()));
    v1::ProposeSubgoalResponse resp;
    const grpc::Status st = client.propose(req, &resp);
    if (!st.ok()) return fail(ctx.io, st);
    if (ctx.json) {
      ctx.io.out << to_json(resp);
    } else {
      ctx.io.out << "subgoal " << resp.subgoal_id() << ": " << resp.subgoal_text() << "  (skill "
                 << resp.skill() << ")\n"
                 << std::fixed << std::setprecision(4) << "value " << resp.value() << "  log_prob "
                 << resp.log_prob() << "  policy v" << resp.policy_version() << "\nprobs";
      for (float p : resp.probs()) ctx.io.out << " " << p;
      ctx.io.out << "\n";
    }
    return 0;
  };
  return c;
}

}  // namespace vlmhrl::client::cli
