// vlmhrl-bench-flamingo: the Flamingo high-level policy on this machine (random init).
// History: the abstract history of an episode with 8 finished subgoals, laid out as
// agent::HistoryBuilder does (docs/design/high-level-policy.md §6.3): a 19-token prefix with o_0,
// then per subgoal 13 tokens (6 of subgoal text, "|image image|" with 2 images, 3 of status),
// so T = 123 tokens, M = 17 images, 9 decision positions.
// Workloads, for the `small` and `distilgpt2` presets:
//   - propose (incremental): the 8th subgoal's segment (13 tokens, 2 new images) appended to a
//     per-episode state that already holds the rest, heads at its last token;
//   - propose (full recompute): encode all 17 images and run all 123 tokens;
//   - update: forward + backward of a minibatch of 4 such episodes (68 images encoded in one
//     batch; BatchNorm with running statistics, as in the rollouts; the running statistics
//     are updated), from fixed PPO-like upstream gradients, TUNE_ALL
//     (everything trains) and FROZEN_ALL (LM frozen).
//
//   vlmhrl-bench-flamingo [--min-time S] [--configs small,distilgpt2] [--threads 1,2]
//                         [--workloads propose,full,update]
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <string>
#include <vector>

#include "vlmhrl/model/flamingo/policy.h"
#include "vlmhrl/model/ops/categorical.h"
#include "vlmhrl/model/rng.h"
#include "vlmhrl/model/threads.h"

#include "bench_util.h"

namespace {

using vlmhrl::bench::cpu_seconds;
using vlmhrl::bench::split;

using namespace vlmhrl::model;
using Clock = std::chrono::steady_clock;

struct Timing {
  double wall = 0.0;  // median wall seconds per run
  double cpu = 0.0;   // process CPU seconds per run (all threads), mean
};

// Two warm-up runs (the second is the first on a merged arena, which touches its pages), then
// runs until min_time has passed (at least 2). The CPU time shows the work done when other
// processes share the cores (wall time then includes waiting).
template <class F>
Timing time_it(double min_time, F&& fn) {
  fn();
  fn();
  std::vector<double> runs;
  const auto start = Clock::now();
  const double c0 = cpu_seconds();
  do {
    const auto t0 = Clock::now();
    fn();
    runs.push_back(std::chrono::duration<double>(Clock::now() - t0).count());
  } while (runs.size() < 2 ||
           std::chrono::duration<double>(Clock::now() - start).count() < min_time);
  const double cpu = (cpu_seconds() - c0) / static_cast<double>(runs.size());
  std::sort(runs.begin(), runs.end());
  return {runs[runs.size() / 2], cpu};
}

struct History {
  std::vector<int32_t> ids;
  std::vector<uint8_t> ml;
  std::vector<int32_t> decisions;
  std::vector<size_t> segment_end;
  std::vector<uint8_t> images;
  int64_t M = 0;
};

History abstract_history(int subgoals, uint64_t seed) {
  Rng rng(seed);
  History h;
  const auto text = [&](int n) {
    for (int k = 0; k < n; ++k) {
      h.ids.push_back(static_cast<int32_t>(rng.below(50000)));
      h.ml.push_back(0);
    }
  };
  const auto group = [&](int n) {  // "|" image*n "|": media at "|" and images 2..n
    h.ids.push_back(91);
    h.ml.push_back(1);
    for (int k = 0; k < n; ++k) {
      h.ids.push_back(9060);
      h.ml.push_back(k > 0 ? 1 : 0);
    }
    h.ids.push_back(91);
    h.ml.push_back(0);
    h.M += n;
  };
  text(13);
  group(1);
  text(3);
  h.decisions.push_back(static_cast<int32_t>(h.ids.size() - 1));
  h.segment_end.push_back(h.ids.size());
  for (int s = 0; s < subgoals; ++s) {
    text(6);
    group(2);
    text(3);
    h.decisions.push_back(static_cast<int32_t>(h.ids.size() - 1));
    h.segment_end.push_back(h.ids.size());
  }
  h.images.resize(static_cast<size_t>(h.M * 147));
  for (size_t k = 0; k < h.images.size(); ++k)
    h.images[k] = static_cast<uint8_t>(rng.below(k % 3 == 0 ? 11 : 6));
  return h;
}

std::vector<int32_t> iota(int64_t n) {
  std::vector<int32_t> v(static_cast<size_t>(n));
  for (int64_t i = 0; i < n; ++i) v[i] = static_cast<int32_t>(i);
  return v;
}

// rate = count / wall seconds.
void row(const char* config, int threads, const char* workload, Timing t, const char* unit,
         double count) {
  std::printf("%-11s %3d %-36s %10.3f %10.3f %10.2f %s\n", config, threads, workload, t.wall * 1e3,
              t.cpu * 1e3, count / t.wall, unit);
  std::fflush(stdout);
}

}  // namespace

int main(int argc, char** argv) {
  double min_time = 2.0;
  std::vector<std::string> configs = {"small", "distilgpt2"};
  std::vector<int> threads = {1, 2};
  std::string workloads = "propose,full,update";
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--min-time" && i + 1 < argc) {
      min_time = std::atof(argv[++i]);
    } else if (a == "--configs" && i + 1 < argc) {
      configs = split(argv[++i]);
    } else if (a == "--workloads" && i + 1 < argc) {
      workloads = argv[++i];
    } else if (a == "--threads" && i + 1 < argc) {
      threads.clear();
      for (const auto& t : split(argv[++i])) threads.push_back(std::atoi(t.c_str()));
    } else {
      std::fprintf(stderr,
                   "usage: vlmhrl-bench-flamingo [--min-time S] [--configs small,distilgpt2] "
                   "[--threads 1,2] [--workloads propose,full,update]\n");
      return 2;
    }
  }
  const int kSubgoals = 8, kMinibatch = 4;
  std::printf("%-11s %3s %-36s %10s %10s %10s\n", "config", "thr", "workload", "wall ms", "cpu ms",
              "rate");
  for (const std::string& name : configs) {
    FlamingoConfig c = FlamingoConfig::preset(name);
    c.resampler.num_media_embeds = std::max(c.resampler.num_media_embeds, 1 + 2 * kSubgoals);
    c.vision.bn_mode = BnMode::kRunningStats;  // rollouts: per-image encoding
    FlamingoPolicy policy(c, 1);
    for (const auto& g : policy.xattn()) {  // open gates: every module's backward runs
      policy.params().value(g.attn_gate()).data[0] = 0.1f;
      policy.params().value(g.ff_gate()).data[0] = 0.1f;
    }
    std::vector<History> episodes;
    for (int e = 0; e < kMinibatch; ++e) episodes.push_back(abstract_history(kSubgoals, 7 + e));
    const History& h = episodes[0];
    const int64_t T = static_cast<int64_t>(h.ids.size());
    for (const int nt : threads) {
      set_num_threads(nt);
      Arena arena;
      // ---- propose, incremental -------------------------------------------------------
      FlamingoEpisodeState st = policy.make_state(T, h.M);
      size_t t0 = 0;
      int64_t m0 = 0;
      for (int s = 0; s < kSubgoals; ++s) {  // prefix and subgoals 1..7
        const size_t t1 = h.segment_end[s];
        const int64_t m = std::count(h.ml.begin() + t0, h.ml.begin() + t1, 1);
        arena.reset();
        policy.extend(st, {h.images.data() + m0 * 147, static_cast<size_t>(m * 147)},
                      {h.ids.data() + t0, t1 - t0}, {h.ml.data() + t0, t1 - t0}, {}, arena);
        t0 = t1;
        m0 += m;
      }
      const size_t t1 = h.segment_end[kSubgoals];
      const int64_t m = std::count(h.ml.begin() + t0, h.ml.begin() + t1, 1);
      const int64_t len = st.lm.length, nm = st.num_media, tau = st.tau;
      const auto wanted = [&](const char* w) { return workloads.find(w) != std::string::npos; };
      if (wanted("propose")) {
        const Timing inc = time_it(min_time, [&] {
          arena.reset();
          policy.extend(st, {h.images.data() + m0 * 147, static_cast<size_t>(m * 147)},
                        {h.ids.data() + t0, t1 - t0}, {h.ml.data() + t0, t1 - t0}, {}, arena);
          // Roll the state back to 7 subgoals (extend only appends rows).
          st.lm.length = len;
          st.num_media = nm;
          st.tau = tau;
        });
        row(name.c_str(), nt, "propose incremental (13 tok, 2 img)", inc, "proposals/s", 1.0);
      }
      // ---- propose, full recompute ----------------------------------------------------
      const int32_t last = h.decisions.back();
      if (wanted("full")) {
        const Timing full = time_it(min_time, [&] {
          arena.reset();
          FlamingoEncodePass ep;
          TensorView lat = policy.encode_images(ep, h.images, iota(h.M), arena);
          FlamingoEpisodePass pass;
          policy.forward(pass, {h.ids, h.ml, {&last, 1}, {}}, lat, arena);
        });
        row(name.c_str(), nt, "propose full (123 tok, 17 img)", full, "proposals/s", 1.0);
      }
      // ---- update: forward + backward, minibatch of 4 episodes ------------------------
      for (const bool frozen : {false, true}) {
        if (!wanted("update")) break;
        policy.params().set_frozen_prefix("lm.", frozen);
        std::vector<uint8_t> all_images;
        std::vector<int32_t> index;
        for (const History& e : episodes) {
          all_images.insert(all_images.end(), e.images.begin(), e.images.end());
          const auto ix = iota(e.M);
          index.insert(index.end(), ix.begin(), ix.end());
        }
        const Timing upd = time_it(min_time, [&] {
          arena.reset();
          policy.zero_grad();  // trainable gradients only (see policy.h)
          FlamingoEncodePass ep;
          TensorView lat = policy.encode_images(ep, all_images, index, arena, true);
          TensorView dlat = arena.alloc_zero({lat.dim(0), lat.dim(1), lat.dim(2)});
          std::vector<FlamingoEpisodePass> passes(episodes.size());
          int64_t row0 = 0;
          for (size_t e = 0; e < episodes.size(); ++e) {
            const History& x = episodes[e];
            const TensorView le = latents_slice(lat, row0, x.M);
            const TensorView de = latents_slice(dlat, row0, x.M);
            const FlamingoEpisode ex{x.ids, x.ml, {x.decisions.data(), x.decisions.size() - 1}, {}};
            const FlamingoOutputs o = policy.forward(passes[e], ex, le, arena);
            const int64_t K = o.logp.dim(0);
            std::vector<int32_t> actions(static_cast<size_t>(K), 3);
            std::vector<float> dl(static_cast<size_t>(K), -0.1f),
                dh(static_cast<size_t>(K), -0.002f), dv(static_cast<size_t>(K), 0.05f);
            TensorView dlogits = arena.alloc_zero({K, o.logp.dim(1)});
            categorical_backward(dlogits, TensorView(dl.data(), {K}), TensorView(dh.data(), {K}),
                                 o.logp, actions);
            policy.backward(passes[e], dlogits, TensorView(dv.data(), {K}), de, arena);
            row0 += x.M;
          }
          policy.encode_backward(ep, dlat, arena);
        });
        row(name.c_str(), nt,
            frozen ? "update fwd+bwd 4 ep, FROZEN_ALL" : "update fwd+bwd 4 ep, TUNE_ALL", upd,
            "episodes/s", kMinibatch);
      }
      policy.params().set_frozen_prefix("lm.", false);
    }
  }
  return 0;
}
