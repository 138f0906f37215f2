// The `vlmhrl` command line: propose, report, train, jobs, watch, cancel, health, info.
// Readable output by default, --json (protobuf JSON) for scripts. Kept in the library so
// tests drive it in-process.
#pragma once

#include <atomic>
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
};

// Runs one command; returns the process exit status (0 ok, 1 the server said no or a job
// ended FAILED/CANCELLED, 2 usage error).
int run_cli(const std::vector<std::string>& args, CliIo io);

// "[#########...........]  45.0%  450000/1000000 frames  iter 12  ..." for a snapshot.
std::string progress_line(const v1::TrainProgress& progress, int bar_width = 30);

}  // namespace vlmhrl::client
