// vlmhrl-bench-hrl: the agent-level high-level policy costs on this machine (random init):
//   - proposals per second through HighLevelAgent::propose (stateless: rebuild the history,
//     encode every image, one forward) and EpisodeCache::propose (incremental: only the last
//     subgoal's tokens and images), on an abstract history of 8 subgoals played with oracle
//     skills on DiscoverHiddenBallBlueBoxR2;
//   - one PPO minibatch update (Algorithm 1: encode the minibatch's images, forward and
//     backward per episode, encode_backward, clip, Adam step) on 4 collected episodes;
//   - rollout collection: primitive steps per second of collect_episode with oracle skills.
// Wall time is the median; CPU time (process, all threads) shows the work done when other
// processes share the cores.
//
// --yardstick: instead, the PyTorch yardstick's high-level workloads (torch_ref.py "HL infer",
// "HL PPO") at its layout and sizes, plus the incremental proposal, for the ratios in
// docs/hrl.md. Median and min wall time and mean CPU time per call.
//
// --dense-adam adds the update with params().zero_grad(), model::clip_grad_norm and Adam::step
// over every parameter (what the row-sparse path replaces, with equal results).
//
// --train-loop: the phases of a real training run instead (bench/hrl_train_loop.h).
//
//   vlmhrl-bench-hrl [--yardstick [--dense-adam] [--histories abstract,full]]
//                    [--configs small,distilgpt2] [--min-time S] [--threads N]
//   vlmhrl-bench-hrl --train-loop [--level L] [--histories abstract,full] [--frames N]
//                    [--warm-iterations N] [--skills pretrained|oracle] [--threads N]
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <string>
#include <vector>

#include "vlmhrl/agent/high_level_agent.h"
#include "vlmhrl/agent/ppo.h"
#include "vlmhrl/agent/rollout.h"
#include "vlmhrl/env/levels.h"
#include "vlmhrl/model/threads.h"

#include "bench_util.h"
#include "hrl_train_loop.h"

namespace {

using vlmhrl::bench::cpu_seconds;
using vlmhrl::bench::split;

using namespace vlmhrl;
using Clock = std::chrono::steady_clock;

struct Timing {
  double wall = 0.0, cpu = 0.0, min = 0.0;  // median wall, mean CPU, min wall (seconds)
};

template <class F>
Timing time_it(double min_time, F&& fn) {
  fn();  // warm-up, then once more: the first call on a merged arena touches its pages
  fn();
  std::vector<double> walls;
  const double c0 = cpu_seconds();
  const auto start = Clock::now();
  while (walls.size() < 2 ||
         std::chrono::duration<double>(Clock::now() - start).count() < min_time) {
    const auto t0 = Clock::now();
    fn();
    walls.push_back(std::chrono::duration<double>(Clock::now() - t0).count());
  }
  Timing t;
  t.cpu = (cpu_seconds() - c0) / static_cast<double>(walls.size());
  std::sort(walls.begin(), walls.end());
  t.wall = walls[walls.size() / 2];
  t.min = walls.front();
  return t;
}

agent::EpisodeRecord play(const env::Level& level, uint64_t seed, int subgoals) {
  env::Env e;
  level.reset(e, seed);
  agent::EpisodeRecord v;
  v.goal = e.mission();
  v.initial_observation.resize(agent::kObservationBytes);
  e.observe(v.initial_observation.data());
  agent::OracleSkillExecutor oracle;
  int prev = -1;
  // Keep the episode going: always pick up the ball the mission does not ask for (subgoal 1
  // is the green ball, 2 the red one), which never ends the episode.
  const int id = v.goal.find("red") != std::string::npos ? 1 : 2;
  for (int k = 0; k < subgoals; ++k) {
    agent::SubgoalRun r = agent::run_subgoal(e, level.subgoals()[id], prev, oracle, 16);
    prev = id;
    v.subgoals.push_back({r.text, std::move(r.observations), r.outcome});
    if (r.episode_done) break;
  }
  return v;
}

// ---- the PyTorch yardstick's workloads (the PyTorch comparison; scripts/setup-yardstick.sh)
// ---------- make_history(n_img): 9 groups of image tokens (n_img spread as evenly as torch_ref
// does), the first 8 each followed by 6 random text tokens; every image token is a media location;
// the heads read the last token. abstract: 17 images, 65 tokens; full: 70 images, 118 tokens.
struct YHistory {
  std::vector<int32_t> ids;
  std::vector<uint8_t> ml;
  std::vector<uint8_t> images;
  int64_t M = 0;
  size_t last_segment = 0;  // first token of subgoal 8's text (the incremental proposal's part)
  int64_t last_segment_media = 0;
};

YHistory yardstick_history(int n_img, uint64_t seed) {
  model::Rng rng(seed);
  YHistory h;
  for (int i = 0; i < 9; ++i) {
    const int per = n_img / 9 + (i < n_img % 9 ? 1 : 0);
    if (i == 8) h.last_segment_media = h.M;
    for (int k = 0; k < per; ++k) {
      h.ids.push_back(9060);
      h.ml.push_back(1);
      ++h.M;
    }
    if (i < 8) {
      if (i == 7) h.last_segment = h.ids.size();
      for (int k = 0; k < 6; ++k) {
        h.ids.push_back(static_cast<int32_t>(rng.below(50000)));
        h.ml.push_back(0);
      }
    }
  }
  if (h.last_segment_media == 0) h.last_segment_media = h.M;
  h.images.resize(static_cast<size_t>(h.M) * agent::kObservationBytes);
  for (auto& b : h.images) b = static_cast<uint8_t>(rng.below(11));
  return h;
}

// The yardstick's model at our module layout: torch_ref.py uses heads = n_head, dim_head =
// d / n_head in the resampler and the cross-attention, a 128-channel vision trunk projected
// to d, max_media 128; run it with the same --latents / --perceiver-depth as the preset.
model::FlamingoConfig yardstick_config(const std::string& name) {
  model::FlamingoConfig c = model::FlamingoConfig::preset(name);
  c.vision.bn_mode = model::BnMode::kRunningStats;
  c.vision.width = 128;
  c.resampler.heads = c.xattn.heads = c.lm.n_head;
  c.resampler.dim_head = c.xattn.dim_head = c.lm.n_embd / c.lm.n_head;
  c.resampler.num_media_embeds = 128;
  return c;
}

void print_row(const std::string& config, const char* workload, const Timing& t) {
  std::printf("  %-11s %-44s median %9.2f ms  min %9.2f ms  cpu %9.2f ms\n", config.c_str(),
              workload, t.wall * 1e3, t.min * 1e3, t.cpu * 1e3);
  std::fflush(stdout);
}

void run_yardstick(const std::vector<std::string>& configs, const std::string& histories,
                   double min_time, bool dense_too) {
  constexpr int kMinibatch = 8;  // torch_ref.py --minibatch default
  for (const std::string& name : configs) {
    const model::FlamingoConfig mc = yardstick_config(name);
    model::FlamingoPolicy policy(mc, 1);
    for (const auto& g : policy.xattn()) {  // open gates, as after some training
      policy.params().value(g.attn_gate()).data[0] = 0.1f;
      policy.params().value(g.ff_gate()).data[0] = 0.1f;
    }
    std::printf("%s (yardstick layout): %lld parameters, L=%d latents, resampler depth %d\n",
                name.c_str(), static_cast<long long>(policy.params().num_parameters()),
                mc.resampler.num_latents, mc.resampler.depth);
    for (const auto& [hist, n_img] : {std::pair<const char*, int>{"abstract", 17}, {"full", 70}}) {
      if (histories.find(hist) == std::string::npos) continue;
      const YHistory h = yardstick_history(n_img, 1);
      const int64_t T = static_cast<int64_t>(h.ids.size());
      const int32_t last = static_cast<int32_t>(T - 1);
      std::vector<int32_t> index(static_cast<size_t>(h.M));
      for (int64_t m = 0; m < h.M; ++m) index[m] = static_cast<int32_t>(m);
      model::Arena arena;
      char label[96];
      // HL infer: a full recompute (encode every image, run every token), as torch_ref does.
      const Timing full = time_it(min_time, [&] {
        arena.reset();
        model::FlamingoEncodePass ep;
        const model::TensorView lat = policy.encode_images(ep, h.images, index, arena);
        model::FlamingoEpisodePass pass;
        policy.forward(pass, {h.ids, h.ml, {&last, 1}, {}}, lat, arena);
      });
      std::snprintf(label, sizeof(label), "HL infer %s, full recompute (%lld tok, %lld img)", hist,
                    static_cast<long long>(T), static_cast<long long>(h.M));
      print_row(name, label, full);
      // The same proposal from the rollout state: only subgoal 8's text and the new images.
      model::FlamingoEpisodeState st = policy.make_state(T, h.M);
      const size_t t0 = h.last_segment;
      const int64_t m0 = h.last_segment_media;
      const size_t ib = agent::kObservationBytes;
      policy.extend(st, {h.images.data(), static_cast<size_t>(m0) * ib}, {h.ids.data(), t0},
                    {h.ml.data(), t0}, {}, arena);
      const int64_t len = st.lm.length, nm = st.num_media, tau = st.tau;
      const Timing inc = time_it(min_time, [&] {
        arena.reset();
        policy.extend(st, {h.images.data() + m0 * ib, static_cast<size_t>(h.M - m0) * ib},
                      {h.ids.data() + t0, h.ids.size() - t0}, {h.ml.data() + t0, h.ml.size() - t0},
                      {}, arena);
        st.lm.length = len;
        st.num_media = nm;
        st.tau = tau;
      });
      std::snprintf(label, sizeof(label), "HL propose %s, incremental (%zu tok, %lld img)", hist,
                    h.ids.size() - t0, static_cast<long long>(h.M - m0));
      print_row(name, label, inc);
      // HL PPO: M=8 histories (same text, own images), fwd+bwd, clip 0.5, Adam.
      std::vector<YHistory> batch;
      std::vector<uint8_t> all_images;
      std::vector<int32_t> all_index;
      for (int e = 0; e < kMinibatch; ++e) {
        YHistory x = h;
        model::Rng rng(100 + static_cast<uint64_t>(e));
        for (auto& b : x.images) b = static_cast<uint8_t>(rng.below(11));
        all_images.insert(all_images.end(), x.images.begin(), x.images.end());
        all_index.insert(all_index.end(), index.begin(), index.end());
        batch.push_back(std::move(x));
      }
      const int64_t L = mc.resampler.num_latents, d = mc.d();
      for (const bool frozen : {false, true}) {
        if (frozen && name != "distilgpt2") break;  // torch_ref: FrozenAll for distilgpt2 only
        policy.params().set_frozen_prefix("lm.", frozen);
        for (const bool sparse_rows : {false, true}) {
          if (!sparse_rows && !dense_too) continue;
          model::Adam adam(policy.params(), model::AdamConfig{});
          agent::SparseRowAdam sparse(policy, adam);
          const Timing upd = time_it(min_time, [&] {
            arena.reset();
            if (sparse_rows)
              policy.zero_grad();
            else
              policy.params().zero_grad();
            model::FlamingoEncodePass ep;
            const model::TensorView lat =
                policy.encode_images(ep, all_images, all_index, arena, true);
            const model::TensorView dlat = arena.alloc_zero({lat.dim(0), L, d});
            const std::vector<std::vector<float>> w = agent::eq1_weights(std::vector<int>(8, 1));
            std::vector<model::FlamingoEpisodePass> passes(batch.size());
            for (size_t e = 0; e < batch.size(); ++e) {
              const model::TensorView le =
                  model::latents_slice(lat, static_cast<int64_t>(e) * h.M, h.M);
              const model::TensorView de =
                  model::latents_slice(dlat, static_cast<int64_t>(e) * h.M, h.M);
              const model::FlamingoOutputs o =
                  policy.forward(passes[e], {batch[e].ids, batch[e].ml, {&last, 1}, {}}, le, arena);
              const int32_t action = 3;
              const float lp_old = -std::log(84.0f), adv = 0.5f, ret = 1.0f, v_old = 0.2f;
              const agent::EpisodeTargets t{
                  {&action, 1}, {&lp_old, 1}, {&v_old, 1}, {&adv, 1}, {&ret, 1}};
              const model::TensorView dlogits = arena.alloc({1, o.logp.dim(1)});
              const model::TensorView dvalue = arena.alloc({1});
              agent::eq1_episode_loss(o.logp, o.entropy, o.value, t, w[e], agent::LossCoefs{},
                                      dlogits, dvalue, arena);
              policy.backward(passes[e], dlogits, dvalue, de, arena);
            }
            policy.encode_backward(ep, dlat, arena);
            if (sparse_rows) {
              sparse.clip_grad_norm(0.5);
              sparse.step();
            } else {
              model::clip_grad_norm(policy.params(), 0.5);
              adam.step();
            }
          });
          std::snprintf(label, sizeof(label), "HL PPO %s %s, M=8, %s",
                        frozen ? "FrozenAll" : "TuneAll", hist,
                        sparse_rows ? "row-sparse Adam" : "dense Adam");
          print_row(name, label, upd);
        }
      }
      policy.params().set_frozen_prefix("lm.", false);
    }
  }
}

}  // namespace

int main(int argc, char** argv) {
  std::string configs = "small";
  double min_time = 3.0;
  int threads = 0;
  bool yardstick = false, dense_adam = false, train_loop = false;
  bench::TrainLoopOptions loop;
  std::string histories = "abstract,full";
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--yardstick") {
      yardstick = true;
    } else if (a == "--train-loop") {
      train_loop = true;
    } else if (a == "--level" && i + 1 < argc) {
      loop.level = argv[++i];
    } else if (a == "--frames" && i + 1 < argc) {
      loop.frames = std::atoll(argv[++i]);
    } else if (a == "--warm-iterations" && i + 1 < argc) {
      loop.warm_iterations = std::atoi(argv[++i]);
    } else if (a == "--skills" && i + 1 < argc) {
      loop.skills = argv[++i];
    } else if (a == "--dense-adam") {
      dense_adam = true;
    } else if (a == "--histories" && i + 1 < argc) {
      histories = argv[++i];
    } else if (a == "--configs" && i + 1 < argc) {
      configs = argv[++i];
    } else if (a == "--min-time" && i + 1 < argc) {
      min_time = std::atof(argv[++i]);
    } else if (a == "--threads" && i + 1 < argc) {
      threads = std::atoi(argv[++i]);
    } else {
      std::fprintf(
          stderr,
          "usage: vlmhrl-bench-hrl [--yardstick [--dense-adam] [--histories abstract,full]] "
          "[--configs small,distilgpt2] [--min-time S] [--threads N]\n"
          "       vlmhrl-bench-hrl --train-loop [--level L] [--histories abstract,full] "
          "[--frames N] [--warm-iterations N] [--skills pretrained|oracle] [--threads N]\n");
      return 2;
    }
  }
  if (threads > 0) model::set_num_threads(threads);
  if (train_loop) {
    loop.histories = histories;
    std::printf("threads %d\n", model::num_threads());
    bench::run_train_loop(loop);
    return 0;
  }
  if (yardstick) {
    std::printf("threads %d\n", model::num_threads());
    run_yardstick(split(configs), histories, min_time, dense_adam);
    return 0;
  }
  const auto tokenizer =
      std::make_shared<const model::BpeTokenizer>(model::BpeTokenizer::from_default_dir());
  const auto level = env::make_level("DiscoverHiddenBallBlueBoxR2");
  std::vector<std::string> texts;
  for (const auto& sg : level->subgoals()) texts.push_back(sg.text);
  std::printf("threads %d\n", model::num_threads());
  for (const std::string& name : split(configs)) {
    model::FlamingoConfig mc = model::FlamingoConfig::preset(name);
    mc.vision.bn_mode = model::BnMode::kRunningStats;
    if (mc.resampler.num_media_embeds < 17) mc.resampler.num_media_embeds = 33;
    auto policy = std::make_shared<model::FlamingoPolicy>(mc, 1);
    agent::HighLevelAgent hla(policy, tokenizer, texts);
    // The first seed whose episode lasts 8 subgoals (else the longest of 64 seeds).
    agent::EpisodeRecord v = play(*level, 5, 8);
    for (uint64_t seed = 100; seed < 164 && v.subgoals.size() < 8; ++seed) {
      agent::EpisodeRecord w = play(*level, seed, 8);
      if (w.subgoals.size() > v.subgoals.size()) v = std::move(w);
    }
    // The 9 proposals of the episode (before subgoal 1, ..., after subgoal 8).
    std::vector<agent::EpisodeRecord> prefixes;
    for (size_t n = 0; n <= v.subgoals.size(); ++n) {
      prefixes.push_back(v);
      prefixes.back().subgoals.resize(n);
    }
    const double P = static_cast<double>(prefixes.size());
    const Timing stateless = time_it(min_time, [&] {
      for (const auto& p : prefixes) hla.propose(p, agent::HistoryMode::kAbstract, false, 1);
    });
    agent::EpisodeCache cache(hla, agent::HistoryMode::kAbstract);
    model::Arena scratch;
    const Timing incremental = time_it(min_time, [&] {
      for (const auto& p : prefixes) cache.propose(p, false, 1, scratch);  // the first rebuilds
    });
    const Timing last =
        time_it(min_time, [&] { hla.propose(v, agent::HistoryMode::kAbstract, false, 1); });
    std::printf("%s: params %lld\n", name.c_str(),
                static_cast<long long>(policy->params().num_parameters()));
    std::printf(
        "  propose stateless, %zu-subgoal history (%zu images): %.2f ms wall, %.2f ms cpu\n",
        v.subgoals.size(), 1 + 2 * v.subgoals.size(), last.wall * 1e3, last.cpu * 1e3);
    std::printf(
        "  episode of %.0f proposals, stateless:   %.2f ms wall per proposal (%.2f ms cpu) "
        "-> %.0f proposals/s wall, %.0f per CPU second\n",
        P, stateless.wall * 1e3 / P, stateless.cpu * 1e3 / P, P / stateless.wall,
        P / stateless.cpu);
    std::printf(
        "  episode of %.0f proposals, EpisodeCache: %.2f ms wall per proposal (%.2f ms cpu) "
        "-> %.0f proposals/s wall, %.0f per CPU second\n",
        P, incremental.wall * 1e3 / P, incremental.cpu * 1e3 / P, P / incremental.wall,
        P / incremental.cpu);

    // Rollouts and the update.
    agent::AgentRng rng(3);
    model::Arena arena;
    agent::OracleSkillExecutor oracle;
    agent::RolloutConfig rc;
    std::vector<agent::HrlEpisode> eps;
    int64_t frames = 0;
    const double c0 = cpu_seconds();
    const auto t0 = Clock::now();
    for (uint64_t s = 0; s < 8; ++s) {
      eps.push_back(agent::collect_episode(*policy, *tokenizer, *level, 200 + s, hla.actions(),
                                           oracle, rc, &rng, arena));
      agent::compute_advantages(eps.back(), 0.99f, 0.99f);
      frames += eps.back().frames;
    }
    const double cw = std::chrono::duration<double>(Clock::now() - t0).count();
    const double cc = cpu_seconds() - c0;
    int K = 0, M = 0, T = 0;
    for (int j = 0; j < 4; ++j) {
      K += eps[j].num_subgoals();
      M += static_cast<int>(eps[j].history.media.size());
      T += static_cast<int>(eps[j].history.ids.size());
    }
    std::printf("  collect: %lld frames in %.2f s wall (%.2f s cpu) -> %.0f frames/s wall\n",
                static_cast<long long>(frames), cw, cc, frames / cw);
    model::Adam adam(policy->params(), model::AdamConfig{});
    agent::HrlPpo ppo(*policy, adam, agent::PpoConfig{}, hla.actions().mask());
    std::vector<agent::HrlEpisode*> batch = {&eps[0], &eps[1], &eps[2], &eps[3]};
    const Timing upd = time_it(min_time, [&] { ppo.update_minibatch(batch); });
    std::printf(
        "  update minibatch (4 episodes, %d subgoals, %d tokens, %d images): %.1f ms wall, "
        "%.1f ms cpu\n",
        K, T, M, upd.wall * 1e3, upd.cpu * 1e3);
    std::fflush(stdout);
  }
  return 0;
}
