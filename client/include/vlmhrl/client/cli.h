// The `vlmhrl` command line: propose, report, train, jobs, watch, cancel, health, info.
// Readable output by default, --json (protobuf JSON) for scripts. Kept in the library so
// tests drive it in-process.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <iosfwd>
#include <string>
#include <vector>

#include "vlmhrl/v1/subgoal.pb.h"

namespace vlmhrl::client {

struct CliIo {
  std::ostream& out;
  std::ostream& err;
  // Set by SIGINT: train/watch detach from the job (which keeps running).
  const std::atomic<bool>* interrupted = nullptr;
  // Redraw the progress bar in place (a terminal) instead of one line per update.
  bool tty = false;
  // The terminal's width in columns (0: unknown, taken as 80); a redrawn line never wraps.
  int columns = 0;
};

// The start of a simulated episode, for `propose --level`: the level's mission and its first
// 147-byte symbolic observation. A binary built with the environment supplies the source;
// without one, --level is refused with a message.
struct LevelStart {
  std::string goal;
  std::string grid;
};
using LevelStartSource = std::function<LevelStart(const std::string& level, std::uint64_t seed)>;

// Runs one command; returns the process exit status (0 ok, 1 the server said no or a job
// ended FAILED/CANCELLED, 2 usage error).
int run_cli(const std::vector<std::string>& args, CliIo io, LevelStartSource levels = {});

// How a progress snapshot is drawn.
struct ProgressStyle {
  int bar_width = 30;
  // Cut the line to this many columns (0: no limit).
  int max_columns = 0;
  // The job evaluates its policy (simulated jobs): show the latest evaluation. REPORTED jobs
  // do not; they show the return of the reported episodes instead.
  bool evaluations = true;
};

// "[#########...........]  45.0%  450000/1000000 frames  iter 12  ..." for a snapshot. The
// fraction and the frames shown never pass the target; frames run past it (the last
// iteration finishing) are shown as "+N".
std::string progress_line(const v1::TrainProgress& progress, const ProgressStyle& style = {});

}  // namespace vlmhrl::client
