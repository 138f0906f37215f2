// vlmhrl-env render: a PNG of a level's start state, or (with --policy expert) a whole
// episode as a GIF or MP4 with the mission, step and action captioned.
#include <CLI/CLI.hpp>
#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <stdexcept>
#include <string>

#include "commands.h"
#include "vlmhrl/env/expert.h"
#include "vlmhrl/env/levels.h"
#include "vlmhrl/env/render.h"

namespace vlmhrl::env::tools {
namespace {

struct Opts {
  std::string level;
  std::uint64_t seed = 0;
  std::string out;
  std::string policy = "none";
  std::string view = "full";
  int tile = kDefaultTileSize;
  double fps = 4.0;
  bool caption = true;
};

// Places b to the right of a, top-aligned, on black.
Image side_by_side(const Image& a, const Image& b) {
  Image out(std::max(a.height, b.height), a.width + b.width);
  for (int y = 0; y < a.height; ++y) std::copy_n(a.at(y, 0), a.width * 3, out.at(y, 0));
  for (int y = 0; y < b.height; ++y) std::copy_n(b.at(y, 0), b.width * 3, out.at(y, a.width));
  return out;
}

Image picture(const Env& env, const Opts& o, TileRenderer& tiles) {
  if (o.view == "agent") return render_agent_view(env, tiles);
  if (o.view == "both") return side_by_side(render_full(env, tiles), render_agent_view(env, tiles));
  return render_full(env, tiles);
}

std::string lower_ext(const std::string& path) {
  std::string ext = std::filesystem::path(path).extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return ext;
}

void run(const Opts& o) {
  if (o.view != "full" && o.view != "agent" && o.view != "both")
    throw std::invalid_argument("--view must be full, agent or both, got '" + o.view + "'");
  if (o.policy != "none" && o.policy != "expert")
    throw std::invalid_argument("--policy must be none or expert, got '" + o.policy + "'");
  const std::string ext = lower_ext(o.out);
  const bool video_out = ext == ".gif" || ext == ".mp4" || ext == ".avi";
  if (ext != ".png" && !video_out) {
    throw std::invalid_argument("--out " + o.out + ": unsupported extension '" + ext +
                                "' (.png for a level's start; .gif, .mp4 or .avi for an episode)");
  }
  if (ext == ".png" && o.policy == "expert") {
    throw std::invalid_argument("--out " + o.out +
                                ": a PNG holds one frame; an expert episode needs .gif, .mp4 or "
                                ".avi (or leave out --policy for the start frame)");
  }
  if (video_out && o.policy != "expert") {
    throw std::invalid_argument("--out " + o.out +
                                ": a video shows an episode; add --policy expert (or write "
                                ".png for the start frame)");
  }
  const auto level = make_level(o.level);
  Env env;
  level->reset(env, o.seed);
  TileRenderer tiles(o.tile);
  auto frame = [&](const std::string& status) {
    const Image img = picture(env, o, tiles);
    if (!o.caption) return img;
    char line[160];
    std::snprintf(line, sizeof line, "step %d/%d  %s", env.step_count(), env.max_steps(),
                  status.c_str());
    return add_caption(img, {env.mission(), line});
  };

  if (ext == ".png") {
    write_png(o.out, frame("start"));
    std::printf("%s\n", o.out.c_str());
    return;
  }
  EpisodeVideo video(o.out, o.fps);
  video.add(frame("start"));
  Expert expert;
  bool success = false;
  for (;;) {
    const Action a = expert.act(env);
    const StepResult r = env.step(a);
    std::string status(action_name(a));
    if (r.terminated && r.status == Status::Success) {
      success = true;
      char buf[64];
      std::snprintf(buf, sizeof buf, "  success, reward %.3f", r.reward);
      status += buf;
    } else if (r.truncated) {
      status += "  out of steps";
    }
    video.add(frame(status));
    if (r.done()) break;
  }
  // Hold the last frame for a second so the outcome can be read.
  const Image last = frame(success ? "success" : "failure");
  for (int i = 0; i < static_cast<int>(o.fps); ++i) video.add(last);
  video.close();
  std::printf("%s %d frames, %s in %d steps\n", o.out.c_str(), video.frames(),
              success ? "success" : "failure", env.step_count());
}

}  // namespace

void register_render_command(CLI::App& app) {
  auto opts = std::make_shared<Opts>();
  CLI::App* cmd = app.add_subcommand(
      "render", "Render a level's start (PNG) or an expert episode (GIF/MP4) as RGB frames");
  cmd->add_option("--level", opts->level, "level name")->required();
  cmd->add_option("--seed", opts->seed, "episode seed (default 0)");
  cmd->add_option("--out", opts->out, "output file: .png, .gif, .mp4 or .avi")->required();
  cmd->add_option("--policy", opts->policy, "none (start frame only) or expert (whole episode)");
  cmd->add_option("--view", opts->view, "full (grid), agent (7x7 view) or both");
  cmd->add_option("--tile", opts->tile, "tile size in pixels (default 32)")
      ->check(CLI::Range(4, 256));
  cmd->add_option("--fps", opts->fps, "frames per second of videos (default 4)")
      ->check(CLI::PositiveNumber);
  cmd->add_flag("!--no-caption", opts->caption, "leave out the mission/step caption");
  cmd->callback([opts] { run(*opts); });
}

}  // namespace vlmhrl::env::tools
