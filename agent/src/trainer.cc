#include "vlmhrl/agent/trainer.h"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <utility>

#include "vlmhrl/base/atomic_file.h"
#include "vlmhrl/base/checksum.h"
#include "vlmhrl/model/safetensors.h"

namespace vlmhrl::agent {

namespace fs = std::filesystem;

namespace {

constexpr const char* kCsvHeader =
    "frames,return_mean,return_std,success_rate,policy_loss,value_loss,entropy,fps,"
    "train_return,train_success,eval_subgoals,eval_frames,capacity_hits_train,capacity_hits_eval";
// Above this share of episodes cut at the model's capacity, a run warns (log and report).
constexpr double kCapacityWarnShare = 0.001;
constexpr uint64_t kTrainSeedModulus = 1'000'000'000;
// Training episode e samples its subgoals from its own stream, mix_seed(seed ^ this, e), so that
// an iteration's episodes are the same whichever process collects them.
constexpr uint64_t kSamplingStream = 0x73616d706c65ULL;

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

double process_cpu_seconds() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

std::vector<std::string> subgoal_texts(const env::Level& level) {
  std::vector<std::string> texts;
  for (const env::Subgoal& sg : level.subgoals()) texts.push_back(sg.text);
  return texts;
}

std::string read_text(const fs::path& path) {
  std::ifstream f(path, std::ios::binary);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

const std::string& meta(const std::map<std::string, std::string>& m, const std::string& key,
                        const fs::path& file) {
  const auto it = m.find(key);
  if (it == m.end())
    throw std::runtime_error("checkpoint " + file.string() + ": __metadata__ has no \"" + key +
                             "\"");
  return it->second;
}

}  // namespace

model::FlamingoConfig hrl_model_config(const HrlTrainConfig& config) {
  model::FlamingoConfig mc = model::FlamingoConfig::preset(config.lm_preset);
  mc.lm_mode = config.lm_mode;
  mc.vision.bn_mode = config.bn_mode;
  mc.vision.input = config.observations;
  if (config.observations == model::VisionInput::kRgb) mc.vision.rgb_size = config.rgb_size;
  mc.lm.embd_pdrop = mc.lm.resid_pdrop = mc.lm.attn_pdrop = 0.0f;
  if (config.customize_model) config.customize_model(mc);
  if (config.max_media > 0) mc.resampler.num_media_embeds = config.max_media;
  mc.validate();
  return mc;
}

HrlTrainer::HrlTrainer(HrlTrainConfig config, std::unique_ptr<SkillExecutor> executor)
    : config_(std::move(config)),
      comm_(config_.comm ? config_.comm : base::single_process()),
      rng_(mix_seed(config_.seed, 0x7261696e)) {
  if (comm_->size() > 1 && config_.bn_mode != model::BnMode::kRunningStats)
    throw std::invalid_argument(
        "hrl trainer: data-parallel training needs --bn running (batch-statistics BatchNorm "
        "normalises over the whole minibatch, which no process holds)");
  if (config_.episodes_per_iteration < config_.ppo.minibatch_episodes)
    throw std::invalid_argument(
        "hrl trainer: episodes_per_iteration " + std::to_string(config_.episodes_per_iteration) +
        " is smaller than minibatch_episodes " + std::to_string(config_.ppo.minibatch_episodes));
  tokenizer_ = std::make_shared<const model::BpeTokenizer>(
      config_.tokenizer_dir.empty() ? model::BpeTokenizer::from_default_dir()
                                    : model::BpeTokenizer::from_dir(config_.tokenizer_dir));
  level_ = env::make_level(config_.level);
  policy_ =
      model::FlamingoPolicy::create(hrl_model_config(config_), config_.lm_checkpoint, config_.seed);
  model::AdamConfig ac;
  ac.lr = config_.lr;
  adam_ = std::make_unique<model::Adam>(policy_->params(), ac);
  actions_ = ActionSpace(subgoal_texts(*level_), policy_->config().heads.num_actions);
  ppo_ = std::make_unique<HrlPpo>(*policy_, *adam_, config_.ppo, actions_.mask(), comm_);
  executor_ =
      executor ? std::move(executor) : make_skill_executor(config_.skills, config_.skills_dir);
  executor_->check_serves(level_->subgoals());
}

HrlTrainer::~HrlTrainer() = default;

IterationStats HrlTrainer::iterate() {
  IterationStats s;
  const auto t0 = std::chrono::steady_clock::now();
  const double c0 = process_cpu_seconds();
  const int N = config_.episodes_per_iteration, P = comm_->size(), me = comm_->rank();
  // Episode e of the iteration is this process's when e mod P is its rank.
  std::vector<HrlEpisode> eps;
  std::vector<int> positions;
  // frames, return, success, subgoals, capacity hits: summed over the processes.
  double sums[5] = {0, 0, 0, 0, 0};
  for (int e = me; e < N; e += P) {
    const auto index = static_cast<uint64_t>(episodes_ + e);
    const uint64_t env_seed = mix_seed(config_.seed, index) % kTrainSeedModulus;
    AgentRng sampling(mix_seed(config_.seed ^ kSamplingStream, index));
    eps.push_back(collect_episode(*policy_, *tokenizer_, *level_, env_seed, actions_, *executor_,
                                  config_.rollout, &sampling, rollout_arena_));
    positions.push_back(e);
    HrlEpisode& ep = eps.back();
    compute_advantages(ep, config_.gamma, config_.lambda);
    sums[0] += ep.frames;
    sums[1] += ep.raw_return;
    sums[2] += ep.success ? 1.0 : 0.0;
    sums[3] += ep.num_subgoals();
    sums[4] += ep.truncated ? 1 : 0;
  }
  comm_->sum(sums);
  episodes_ += N;
  frames_ += static_cast<int64_t>(sums[0]);
  s.capacity_hits = static_cast<int>(sums[4]);
  capacity_hits_ += s.capacity_hits;
  s.episodes = N;
  s.train_return_mean = sums[1] / N;
  s.train_success_rate = sums[2] / N;
  s.subgoals_mean = sums[3] / N;
  s.collect_seconds = seconds_since(t0);
  const double c1 = process_cpu_seconds();
  s.collect_cpu_seconds = c1 - c0;
  const auto t1 = std::chrono::steady_clock::now();
  s.update = ppo_->update_shared(eps, positions, N, rng_);
  s.update_seconds = seconds_since(t1);
  s.update_cpu_seconds = process_cpu_seconds() - c1;
  ++iterations_;
  s.iteration = iterations_;
  s.frames = frames_;
  wall_seconds_ += s.collect_seconds + s.update_seconds;
  return s;
}

EvalStats HrlTrainer::evaluate(int episodes) {
  return evaluate(*policy_, episodes);
}

EvalStats HrlTrainer::evaluate(model::FlamingoPolicy& policy, int episodes) {
  EvalStats r;
  r.episodes = episodes;
  // return, return^2, success, subgoals, frames, capacity hits: summed over the processes,
  // each of which plays the episodes i with i mod P = its rank.
  double sums[6] = {0, 0, 0, 0, 0, 0};
  for (int i = comm_->rank(); i < episodes; i += comm_->size()) {
    const HrlEpisode ep =
        collect_episode(policy, *tokenizer_, *level_, config_.eval_seed_base + i, actions_,
                        *executor_, config_.rollout, nullptr, rollout_arena_);
    sums[0] += ep.raw_return;
    sums[1] += ep.raw_return * ep.raw_return;
    sums[2] += ep.success ? 1.0 : 0.0;
    sums[3] += ep.num_subgoals();
    sums[4] += ep.frames;
    sums[5] += ep.truncated ? 1 : 0;
  }
  comm_->sum(sums);
  r.capacity_hits = static_cast<int>(sums[5]);
  if (episodes > 0) {
    r.return_mean = sums[0] / episodes;
    r.return_std = std::sqrt(std::max(0.0, sums[1] / episodes - r.return_mean * r.return_mean));
    r.success_rate = sums[2] / episodes;
    r.subgoals_mean = sums[3] / episodes;
    r.frames_mean = sums[4] / episodes;
  }
  return r;
}

uint64_t HrlTrainer::state_checksum() const {
  base::Fnv1a h;
  model::ParamStore& ps = policy_->params();
  const size_t n = ps.size();
  h.add(ps.data(), n * sizeof(float));
  h.add(adam_->m(), n * sizeof(float));
  h.add(adam_->v(), n * sizeof(float));
  for (int k = 0; k < 2; ++k) {
    const model::TensorView m = policy_->vision().running_mean(k);
    const model::TensorView v = policy_->vision().running_var(k);
    h.add(m.data, sizeof(float) * static_cast<size_t>(m.numel()));
    h.add(v.data, sizeof(float) * static_cast<size_t>(v.numel()));
  }
  return h.value();
}

void HrlTrainer::check_processes_agree(const std::string& when) {
  if (comm_->size() == 1) return;
  base::Fnv1a h;
  const int64_t counters[5] = {frames_, iterations_, episodes_, next_eval_frames_, capacity_hits_};
  h.add(counters, sizeof(counters));
  const std::array<uint64_t, 4> rng = rng_.state();
  h.add(rng.data(), sizeof(rng));
  const uint64_t state = state_checksum();
  h.add(&state, sizeof(state));
  base::require_same_everywhere(*comm_, h.value(), "hrl trainer: the training state " + when);
}

void HrlTrainer::save_checkpoint(const fs::path& dir) {
  fs::create_directories(dir);
  std::map<std::string, std::string> md;
  md["level"] = config_.level;
  md["frames"] = std::to_string(frames_);
  md["iterations"] = std::to_string(iterations_);
  policy_->save(dir / "policy.safetensors", md);
  model::SafetensorsWriter w;
  w.set_metadata("format", "vlmhrl-hrl-train");
  w.set_metadata("adam_steps", std::to_string(adam_->steps()));
  w.set_metadata("frames", std::to_string(frames_));
  w.set_metadata("iterations", std::to_string(iterations_));
  w.set_metadata("episodes", std::to_string(episodes_));
  w.set_metadata("next_eval_frames", std::to_string(next_eval_frames_));
  w.set_metadata("capacity_hits", std::to_string(capacity_hits_));
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%.17g", wall_seconds_);
  w.set_metadata("wall_seconds", buf);
  w.set_metadata("level", config_.level);
  w.set_metadata("seed", std::to_string(config_.seed));
  const auto st = rng_.state();
  for (int i = 0; i < 4; ++i) w.set_metadata("rng" + std::to_string(i), std::to_string(st[i]));
  const size_t n = policy_->params().size();
  w.add_f32("adam.m", {static_cast<int64_t>(n)}, std::span<const float>(adam_->m(), n));
  w.add_f32("adam.v", {static_cast<int64_t>(n)}, std::span<const float>(adam_->v(), n));
  w.write(dir / "train.safetensors");
}

void HrlTrainer::load_checkpoint(const fs::path& dir) {
  policy_->load(model::SafetensorsFile::open(dir / "policy.safetensors"));
  const fs::path tp = dir / "train.safetensors";
  const model::SafetensorsFile f = model::SafetensorsFile::open(tp);
  const auto& md = f.metadata();
  if (meta(md, "format", tp) != "vlmhrl-hrl-train")
    throw std::runtime_error("checkpoint " + tp.string() + ": not a vlmhrl-hrl-train file");
  if (meta(md, "level", tp) != config_.level)
    throw std::runtime_error("checkpoint " + tp.string() + ": trained on level " +
                             meta(md, "level", tp) + ", this run is " + config_.level);
  const size_t n = policy_->params().size();
  const model::TensorEntry& em = f.at("adam.m");
  const model::TensorEntry& ev = f.at("adam.v");
  if (em.numel() != static_cast<int64_t>(n) || ev.numel() != static_cast<int64_t>(n))
    throw std::runtime_error("checkpoint " + tp.string() + ": Adam state has " +
                             std::to_string(em.numel()) + " entries, the policy " +
                             std::to_string(n));
  f.read_f32(em, std::span<float>(adam_->m(), n));
  f.read_f32(ev, std::span<float>(adam_->v(), n));
  adam_->set_steps(std::stoll(meta(md, "adam_steps", tp)));
  ppo_->optimizer_state_changed();
  frames_ = std::stoll(meta(md, "frames", tp));
  iterations_ = std::stoll(meta(md, "iterations", tp));
  episodes_ = std::stoll(meta(md, "episodes", tp));
  next_eval_frames_ = std::stoll(meta(md, "next_eval_frames", tp));
  // Absent in checkpoints written before capacity hits were counted.
  const auto hits = md.find("capacity_hits");
  capacity_hits_ = hits == md.end() ? 0 : std::stoll(hits->second);
  wall_seconds_ = std::stod(meta(md, "wall_seconds", tp));
  std::array<uint64_t, 4> st{};
  for (int i = 0; i < 4; ++i) st[i] = std::stoull(meta(md, "rng" + std::to_string(i), tp));
  rng_.set_state(st);
}

bool HrlTrainer::capacity_warning() const {
  return episodes_ > 0 &&
         static_cast<double>(capacity_hits_) > kCapacityWarnShare * static_cast<double>(episodes_);
}

std::string HrlTrainer::capacity_summary() const {
  char buf[256];
  std::snprintf(buf, sizeof(buf),
                "%lld of %lld training episodes (%.3f%%) were cut at the model's capacity (%d "
                "images, %d tokens)%s",
                static_cast<long long>(capacity_hits_), static_cast<long long>(episodes_),
                episodes_ > 0 ? 100.0 * static_cast<double>(capacity_hits_) / episodes_ : 0.0,
                policy_->config().resampler.num_media_embeds, policy_->config().lm.n_positions,
                capacity_hits_ > 0 ? ": raise --max-media" : "");
  return buf;
}

bool HrlTrainer::resume() {
  if (config_.out_dir.empty()) return false;
  const fs::path latest = config_.out_dir / "checkpoints" / "latest";
  if (!fs::exists(latest)) return false;
  std::string name = read_text(latest);
  while (!name.empty() && (name.back() == '\n' || name.back() == ' ')) name.pop_back();
  load_checkpoint(config_.out_dir / "checkpoints" / name);
  return true;
}

std::shared_ptr<const model::FlamingoPolicy> HrlTrainer::snapshot_policy(
    const fs::path& scratch_file) {
  policy_->save(scratch_file);
  return std::shared_ptr<const model::FlamingoPolicy>(
      model::FlamingoPolicy::from_checkpoint(scratch_file));
}

EvalStats HrlTrainer::run(const std::atomic<bool>* cancel, HrlProgressListener* listener,
                          bool print) {
  // Process 0 alone writes files and prints; every process runs the same collectives.
  const bool files = !config_.out_dir.empty() && comm_->is_root();
  print = print && comm_->is_root();
  const fs::path ckdir = config_.out_dir / "checkpoints";
  const fs::path csv_path = config_.out_dir / "eval.csv";
  if (files) {
    fs::create_directories(ckdir);
    // Keep only the rows the checkpoint already covers (a crash after a row but before the
    // next checkpoint would otherwise repeat frames).
    std::string kept = std::string(kCsvHeader) + "\n";
    if (fs::exists(csv_path)) {
      std::istringstream in(read_text(csv_path));
      std::string line;
      std::getline(in, line);
      while (std::getline(in, line)) {
        if (line.empty()) continue;
        const int64_t f = std::stoll(line.substr(0, line.find(',')));
        if (iterations_ > 0 && f <= frames_) kept += line + "\n";
      }
    }
    base::write_file_atomically(csv_path, kept);
  }
  auto checkpoint = [&]() {
    check_processes_agree("at iteration " + std::to_string(iterations_));
    if (!files) return;
    const std::string name = "iter-" + std::to_string(iterations_);
    const fs::path tmp = ckdir / (name + ".tmp"), dst = ckdir / name;
    fs::remove_all(tmp);
    save_checkpoint(tmp);
    fs::remove_all(dst);
    fs::rename(tmp, dst);
    base::write_file_atomically(ckdir / "latest", name + "\n");
    base::copy_file_atomically(dst / "policy.safetensors", config_.out_dir / "policy.safetensors");
    // Keep the two newest iteration directories.
    std::vector<std::pair<int64_t, fs::path>> dirs;
    for (const auto& e : fs::directory_iterator(ckdir)) {
      const std::string fn = e.path().filename().string();
      if (e.is_directory() && fn.starts_with("iter-") && !fn.ends_with(".tmp"))
        dirs.emplace_back(std::stoll(fn.substr(5)), e.path());
    }
    std::sort(dirs.begin(), dirs.end());
    for (size_t i = 0; i + 2 < dirs.size(); ++i) fs::remove_all(dirs[i].second);
    if (listener) listener->on_checkpoint(config_.out_dir / "policy.safetensors");
  };

  LossTerms window_terms;
  int window_iters = 0;
  double window_train_return = 0.0, window_train_success = 0.0;
  int64_t window_hits = 0;
  int64_t window_frames0 = frames_;
  double window_wall0 = wall_seconds_;
  auto last_ckpt = std::chrono::steady_clock::now();
  EvalStats last_eval;
  auto do_eval = [&](HrlProgress& p) {
    last_eval = evaluate(config_.eval_episodes);
    p.has_eval = true;
    p.eval = last_eval;
    const double dw = wall_seconds_ - window_wall0;
    const double fps = dw > 0 ? static_cast<double>(frames_ - window_frames0) / dw : 0.0;
    if (files) {
      const double inv = window_iters > 0 ? 1.0 / window_iters : 0.0;
      char row[384];
      std::snprintf(row, sizeof(row),
                    "%lld,%.6f,%.6f,%.4f,%.6f,%.6f,%.6f,%.2f,%.6f,%.4f,%.3f,%.2f,%lld,%d\n",
                    static_cast<long long>(frames_), last_eval.return_mean, last_eval.return_std,
                    last_eval.success_rate, window_terms.policy * inv, window_terms.value * inv,
                    window_terms.entropy * inv, fps, window_train_return * inv,
                    window_train_success * inv, last_eval.subgoals_mean, last_eval.frames_mean,
                    static_cast<long long>(window_hits), last_eval.capacity_hits);
      std::ofstream(csv_path, std::ios::app) << row;
    }
    if (print)
      std::fprintf(stderr,
                   "[hrl] eval at %lld frames: return %.3f +- %.3f, success %.3f, %.1f subgoals, "
                   "%.1f frames per episode\n",
                   static_cast<long long>(frames_), last_eval.return_mean, last_eval.return_std,
                   last_eval.success_rate, last_eval.subgoals_mean, last_eval.frames_mean);
    if (print && capacity_warning())
      std::fprintf(stderr, "[hrl] WARNING: %s\n", capacity_summary().c_str());
    window_terms = LossTerms{};
    window_iters = 0;
    window_train_return = window_train_success = 0.0;
    window_hits = 0;
    window_frames0 = frames_;
    window_wall0 = wall_seconds_;
    next_eval_frames_ = frames_ + config_.eval_interval_frames;
  };

  if (frames_ >= next_eval_frames_ && frames_ < config_.frames) {
    HrlProgress p;
    do_eval(p);
    if (listener) listener->on_progress(p);
  }
  // Every process checkpoints and stops after the same iteration: process 0's clock decides
  // the checkpoints, and a stop request (SIGTERM) on any process stops them all.
  auto agree = [&](bool root_flag) {
    double f[2] = {comm_->is_root() && root_flag ? 1.0 : 0.0, cancel && cancel->load() ? 1.0 : 0.0};
    comm_->sum(f);
    return std::pair<bool, bool>(f[0] > 0.0, f[1] > 0.0);
  };
  // Every process must start from the same state (a resumed run: an output folder they all
  // see).
  check_processes_agree("at the start (iteration " + std::to_string(iterations_) +
                        "; is the output folder shared by every process?)");
  bool stop = agree(false).second;
  while (frames_ < config_.frames && !stop) {
    HrlProgress p;
    p.iteration = iterate();
    window_terms += p.iteration.update.terms;
    ++window_iters;
    window_train_return += p.iteration.train_return_mean;
    window_train_success += p.iteration.train_success_rate;
    window_hits += p.iteration.capacity_hits;
    p.fps = wall_seconds_ > window_wall0
                ? static_cast<double>(frames_ - window_frames0) / (wall_seconds_ - window_wall0)
                : 0.0;
    char line[512];
    const IterationStats& s = p.iteration;
    std::snprintf(line, sizeof(line),
                  "[hrl] iter %lld frames %lld/%lld | train return %.3f success %.2f subgoals "
                  "%.1f | loss %.4f pol %.4f val %.4f ent %.4f gnorm %.3f | %.0f fps "
                  "(collect %.2fs update %.2fs)",
                  static_cast<long long>(s.iteration), static_cast<long long>(s.frames),
                  static_cast<long long>(config_.frames), s.train_return_mean, s.train_success_rate,
                  s.subgoals_mean, s.update.terms.loss, s.update.terms.policy, s.update.terms.value,
                  s.update.terms.entropy, s.update.grad_norm, p.fps, s.collect_seconds,
                  s.update_seconds);
    p.line = line;
    if (print) std::fprintf(stderr, "%s\n", line);
    if (frames_ >= next_eval_frames_ || frames_ >= config_.frames) do_eval(p);
    if (listener) listener->on_progress(p);
    const auto [checkpoint_due, stop_requested] =
        agree(seconds_since(last_ckpt) >= config_.checkpoint_seconds);
    if (checkpoint_due) {
      checkpoint();
      last_ckpt = std::chrono::steady_clock::now();
    }
    stop = stop_requested;
  }
  checkpoint();
  if (print)
    std::fprintf(stderr, "[hrl] %s%s\n", capacity_warning() ? "WARNING: " : "",
                 capacity_summary().c_str());
  // A stopped run reports without spending another evaluation.
  if (last_eval.episodes == 0 && !stop) last_eval = evaluate(config_.eval_episodes);
  return last_eval;
}

}  // namespace vlmhrl::agent
