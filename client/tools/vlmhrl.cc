// vlmhrl: command-line client of a vlmhrl server (see `vlmhrl --help`).
#include <sys/ioctl.h>
#include <unistd.h>

#include <atomic>
#include <csignal>
#include <iostream>

#include "vlmhrl/client/cli.h"
#ifdef VLMHRL_CLI_LEVELS
#include "vlmhrl/agent/env_api.h"
#endif

namespace {
std::atomic<bool> g_interrupted{false};
void on_sigint(int /*sig*/) {
  g_interrupted = true;
}

#ifdef VLMHRL_CLI_LEVELS
// `propose --level`: a fresh episode of the level, as the simulated robots start theirs.
vlmhrl::client::LevelStart level_start(const std::string& level, std::uint64_t seed) {
  vlmhrl::agent::Env env;
  vlmhrl::agent::make_level(level)->reset(env, seed);
  vlmhrl::client::LevelStart start;
  start.goal = env.mission();
  start.grid.resize(147);
  env.observe(reinterpret_cast<std::uint8_t*>(start.grid.data()));
  return start;
}
#endif
}  // namespace

int main(int argc, char** argv) {
  struct sigaction sa {};
  sa.sa_handler = on_sigint;
  sigemptyset(&sa.sa_mask);
  sigaction(SIGINT, &sa, nullptr);
  std::vector<std::string> args(argv + 1, argv + argc);
  const bool tty = isatty(STDOUT_FILENO) == 1;
  struct winsize ws {};
  const int columns = tty && ioctl(STDOUT_FILENO, TIOCGWINSZ, &ws) == 0 ? ws.ws_col : 0;
  vlmhrl::client::LevelStartSource levels;
#ifdef VLMHRL_CLI_LEVELS
  levels = level_start;
#endif
  return vlmhrl::client::run_cli(args, {std::cout, std::cerr, &g_interrupted, tty, columns},
                                 levels);
}
