// vlmhrl: command-line client of a vlmhrl server (see `vlmhrl --help`).
#include <unistd.h>

#include <atomic>
#include <csignal>
#include <iostream>

#include "vlmhrl/client/cli.h"

namespace {
std::atomic<bool> g_interrupted{false};
void on_sigint(int /*sig*/) {
  g_interrupted = true;
}
}  // namespace

int main(int argc, char** argv) {
  struct sigaction sa {};
  sa.sa_handler = on_sigint;
  sigemptyset(&sa.sa_mask);
  sigaction(SIGINT, &sa, nullptr);
  std::vector<std::string> args(argv + 1, argv + argc);
  return vlmhrl::client::run_cli(
      args, {std::cout, std::cerr, &g_interrupted, isatty(STDOUT_FILENO) == 1});
}
