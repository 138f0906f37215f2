// vlmhrl-bench-gpt2: GPT-2 throughput on this machine, random (Hugging Face) init.
// For the `small` and `distilgpt2` configs, on 1 and 2 threads:
//   - forward (hidden states after ln_f; the LM head is not computed) at T = 128 and 512,
//   - forward + backward (from a fixed d(hidden)) at the same lengths,
//   - key/value-cached decode: a 256-token prefix, then 16 new tokens one at a time.
// One sequence per call. Tokens per second = T / (wall seconds per call). The process CPU
// time per call is printed too: on a shared machine it shows how much of the wall time was
// spent computing (for 1 thread, cpu ~ wall when the machine is otherwise idle).
//
//   vlmhrl-bench-gpt2 [--min-time S] [--configs small,distilgpt2] [--threads 1,2]
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <string>
#include <vector>

#include "vlmhrl/model/gpt2.h"
#include "vlmhrl/model/rng.h"
#include "vlmhrl/model/threads.h"

#include "bench_util.h"

namespace {

using vlmhrl::bench::cpu_seconds;
using vlmhrl::bench::split;

using namespace vlmhrl::model;
using Clock = std::chrono::steady_clock;

struct Timing {
  double wall, cpu;  // median seconds per run
};

// Runs fn once to warm up, then repeatedly until min_time has passed (at least 2 runs).
template <class F>
Timing time_it(double min_time, F&& fn) {
  fn();
  std::vector<double> wall, cpu;
  const auto start = Clock::now();
  do {
    const auto t0 = Clock::now();
    const double c0 = cpu_seconds();
    fn();
    cpu.push_back(cpu_seconds() - c0);
    wall.push_back(std::chrono::duration<double>(Clock::now() - t0).count());
  } while (wall.size() < 2 ||
           std::chrono::duration<double>(Clock::now() - start).count() < min_time);
  std::sort(wall.begin(), wall.end());
  std::sort(cpu.begin(), cpu.end());
  return {wall[wall.size() / 2], cpu[cpu.size() / 2]};
}

}  // namespace

int main(int argc, char** argv) {
  double min_time = 2.0;
  std::vector<std::string> configs = {"small", "distilgpt2"};
  std::vector<int> threads = {1, 2};
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--min-time" && i + 1 < argc) {
      min_time = std::atof(argv[++i]);
    } else if (a == "--configs" && i + 1 < argc) {
      configs = split(argv[++i]);
    } else if (a == "--threads" && i + 1 < argc) {
      threads.clear();
      for (const auto& t : split(argv[++i])) threads.push_back(std::atoi(t.c_str()));
    } else {
      std::fprintf(stderr,
                   "usage: vlmhrl-bench-gpt2 [--min-time S] [--configs small,distilgpt2] "
                   "[--threads 1,2]\n");
      return 2;
    }
  }
  std::printf("%-11s %3s %-22s %5s %10s %10s %10s\n", "config", "thr", "workload", "T", "wall ms",
              "cpu ms", "tokens/s");
  for (const std::string& name : configs) {
    const Gpt2Config c = Gpt2Config::preset(name);
    Gpt2 model(c);
    Rng rng(1);
    model.init_random(rng);
    std::vector<int32_t> ids(1024);
    for (auto& id : ids) id = static_cast<int32_t>(rng.below(c.vocab_size));
    std::vector<float> dhidden(512 * static_cast<size_t>(c.n_embd));
    for (auto& v : dhidden) v = rng.uniform(-1.0f, 1.0f);
    Arena arena;
    Gpt2Pass pass;
    for (const int nt : threads) {
      set_num_threads(nt);
      const auto row = [&](const char* what, int T, Timing t, int tokens) {
        std::printf("%-11s %3d %-22s %5d %10.2f %10.2f %10.1f\n", name.c_str(), nt, what, T,
                    t.wall * 1e3, t.cpu * 1e3, tokens / t.wall);
        std::fflush(stdout);
      };
      for (const int T : {128, 512}) {
        const std::span<const int32_t> seq(ids.data(), T);
        const Timing fwd = time_it(min_time, [&] {
          arena.reset();
          model.forward(pass, seq, arena);
        });
        row("forward", T, fwd, T);
        const Timing fb = time_it(min_time, [&] {
          arena.reset();
          model.params().zero_grad();
          model.forward(pass, seq, arena);
          model.backward(pass, TensorView(dhidden.data(), {T, c.n_embd}), arena);
        });
        row("forward+backward", T, fb, T);
      }
      // KV-cached decode: prefix of 256, then 16 tokens one by one.
      Gpt2KvCache cache = model.make_kv_cache(256 + 16);
      const std::span<const int32_t> prefix(ids.data(), 256);
      const Timing pre = time_it(min_time, [&] {
        cache.reset();
        arena.reset();
        model.forward_cached(cache, prefix, arena);
      });
      row("kv prefix (cached)", 256, pre, 256);
      const Timing dec = time_it(min_time, [&] {
        cache.length = 256;  // keep the prefix, redo the 16 new tokens
        for (int k = 0; k < 16; ++k) {
          arena.reset();
          model.forward_cached(cache, std::span<const int32_t>(ids.data() + 256 + k, 1), arena);
        }
      });
      row("kv decode 16 after 256", 16, dec, 16);
    }
  }
  return 0;
}
