#include "vlmhrl/skills/train_loop.h"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <string>

#include "vlmhrl/base/atomic_file.h"
#include "vlmhrl/base/checksum.h"
#include "vlmhrl/model/safetensors.h"
#include "vlmhrl/model/threads.h"
#include "vlmhrl/skills/checkpoint.h"
#include "vlmhrl/skills/evaluate.h"

namespace vlmhrl::skills {

namespace {

std::string fmt(double v, int prec = 4) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", prec, v);
  return buf;
}

double meta_double(const Metadata& m, const std::string& k, double def) {
  auto it = m.find(k);
  return it == m.end() ? def : std::stod(it->second);
}

}  // namespace

namespace {

// A resumed job keeps only the CSV rows its checkpoint covers: rows written after the last
// checkpoint are run again and would otherwise appear twice, from two trajectories.
void trim_csv_to_frames(const std::filesystem::path& csv, int64_t frames) {
  std::ifstream in(csv);
  if (!in) return;
  std::string line, kept;
  if (!std::getline(in, line)) return;
  kept = line + "\n";
  while (std::getline(in, line))
    if (!line.empty() && std::stoll(line.substr(0, line.find(','))) <= frames) kept += line + "\n";
  in.close();
  base::write_file_atomically(csv, kept);
}

// FNV-1a of the weights, BatchNorm statistics and Adam moments (equal on every process).
uint64_t state_checksum(ACModel& model, model::Adam& adam) {
  base::Fnv1a h;
  const size_t n = model.params().size();
  h.add(model.params().data(), n * sizeof(float));
  h.add(model.buffers().data(), model.buffers().size() * sizeof(float));
  h.add(adam.m(), n * sizeof(float));
  h.add(adam.v(), n * sizeof(float));
  return h.value();
}

}  // namespace

int run_training(const TrainJob& job) {
  namespace fs = std::filesystem;
  // Data parallel: every process runs this loop on the same decisions (the collection and the
  // evaluations are replicated, so their results agree); process 0 alone writes and prints.
  const std::shared_ptr<base::Communicator> comm = job.comm ? job.comm : base::single_process();
  const bool root = comm->is_root();
  fs::create_directories(job.out_dir);
  const fs::path state_path = job.out_dir / "state.safetensors";
  const fs::path best_path = job.out_dir / "best.safetensors";
  const fs::path final_path = job.out_dir / "final.safetensors";
  const fs::path confirmed_path = job.out_dir / "confirmed.safetensors";
  const fs::path csv_path = job.out_dir / "eval.csv";

  ACModel model(job.config.seed);
  Vocab vocab;
  const bool warm_start = !job.init_weights.empty() && !fs::exists(state_path);
  if (warm_start) {
    load_checkpoint(job.init_weights, model, vocab);
    if (root)
      std::fprintf(stderr, "[%s] warm start from %s (%d words)\n", job.name.c_str(),
                   job.init_weights.c_str(), vocab.size());
  }
  Trainer trainer(job.config, model, vocab, comm);
  double wall = 0.0, best_success = -1.0, best_return = 0.0;
  int64_t best_frames = 0;
  std::string status = "training";
  bool finished = false;
  if (fs::exists(state_path)) {
    const Metadata m = load_checkpoint(state_path, model, vocab, &trainer.adam());
    const auto frames = static_cast<int64_t>(meta_double(m, "frames", 0));
    const auto updates = static_cast<int64_t>(meta_double(m, "updates", 0));
    trainer.set_progress(frames, updates);
    wall = meta_double(m, "wall_seconds", 0);
    best_success = meta_double(m, "best_success", -1);
    best_return = meta_double(m, "best_return", 0);
    best_frames = static_cast<int64_t>(meta_double(m, "best_frames", 0));
    status = m.count("status") ? m.at("status") : "training";
    if (root) trim_csv_to_frames(csv_path, frames);
    if (root)
      std::fprintf(
          stderr, "[%s] resumed from %s at %lld frames (%.0f s so far, best success %.3f)\n",
          job.name.c_str(), state_path.c_str(), static_cast<long long>(frames), wall, best_success);
    if (status == "done" &&
        (job.target_success > 0.0 ? best_success >= job.target_success : frames >= job.frames)) {
      if (root)
        std::fprintf(stderr, "[%s] already finished: %s\n", job.name.c_str(), final_path.c_str());
      finished = true;
    }
  }
  // Every process must have resumed the same state (an output folder they all see).
  if (comm->size() > 1) {
    base::Fnv1a h;
    const int64_t counters[2] = {trainer.frames(), trainer.updates()};
    h.add(counters, sizeof(counters));
    h.add(status.data(), status.size());
    const uint64_t state = state_checksum(model, trainer.adam());
    h.add(&state, sizeof(state));
    require_same_everywhere(*comm, h.value(),
                            job.name + ": the state resumed from " + state_path.string() +
                                " (is the output folder shared by every process?)");
  }
  if (finished) return 0;
  // The best confirmation so far lives in its file's metadata, so it survives restarts.
  double best_confirmed =
      fs::exists(confirmed_path)
          ? meta_double(model::SafetensorsFile::open(confirmed_path).metadata(), "eval_success", -1)
          : -1.0;
  // Process 0's view, before it creates the file (the sum orders the check before the open).
  double csv_flag[1] = {root && !fs::exists(csv_path) ? 1.0 : 0.0};
  comm->sum(csv_flag);
  const bool new_csv = csv_flag[0] > 0.0;
  std::ofstream csv;
  if (root) csv.open(csv_path, std::ios::app);
  if (new_csv)
    csv << "frames,return_mean,return_std,success_rate,policy_loss,value_loss,entropy,fps,"
           "train_return,train_success\n";

  auto base_meta = [&]() {
    Metadata m;
    m["name"] = job.name;
    if (!job.skill.empty()) m["skill"] = job.skill;
    m["level"] = job.config.level;
    m["seed"] = std::to_string(job.config.seed);
    m["frames"] = std::to_string(trainer.frames());
    m["updates"] = std::to_string(trainer.updates());
    m["bc_frames"] = std::to_string(job.config.bc_frames);
    m["wall_seconds"] = fmt(wall, 1);
    if (!job.init_weights.empty()) m["init_weights"] = job.init_weights.filename().string();
    return m;
  };
  auto save_state = [&]() {
    if (comm->size() > 1)
      require_same_everywhere(
          *comm, state_checksum(model, trainer.adam()),
          job.name + ": the training state at update " + std::to_string(trainer.updates()));
    if (!root) return;
    Metadata m = base_meta();
    m["status"] = status;
    m["best_success"] = fmt(best_success, 4);
    m["best_return"] = fmt(best_return, 4);
    m["best_frames"] = std::to_string(best_frames);
    save_checkpoint(state_path, model, vocab, m, &trainer.adam());
  };

  if (job.eval_at_start && new_csv && trainer.frames() == 0) {
    const EvalResult ev =
        evaluate(model, vocab, job.config.level, job.eval_episodes, job.config.seed);
    csv << "0," << fmt(ev.return_mean, 5) << ',' << fmt(ev.return_std, 5) << ','
        << fmt(ev.success_rate, 4) << ",0,0,0,0,0,0\n";
    csv.flush();
    if (root)
      std::fprintf(stderr, "[%s eval] frames 0 success %.3f return %.3f +- %.3f steps %.1f\n",
                   job.name.c_str(), ev.success_rate, ev.return_mean, ev.return_std, ev.steps_mean);
  }
  auto last_ckpt = std::chrono::steady_clock::now();
  auto seg_start = std::chrono::steady_clock::now();
  double wall_at_seg = wall;
  int64_t frames_at_eval = trainer.frames();
  double secs_at_eval = wall;
  double pol = 0, val = 0, ent = 0;
  int since_eval = 0;
  // Sampled training episodes finished since the last row (the greedy evaluation's companion).
  double train_return_sum = 0;
  int64_t train_episodes = 0, train_successes = 0;
  while (trainer.frames() < job.frames) {
    const UpdateStats st = trainer.update();
    wall = wall_at_seg +
           std::chrono::duration<double>(std::chrono::steady_clock::now() - seg_start).count();
    pol += st.policy_loss, val += st.value_loss, ent += st.entropy, ++since_eval;
    train_return_sum += st.return_sum, train_episodes += st.episodes,
        train_successes += st.successes;
    const double fps = (st.collect_seconds + st.update_seconds) > 0
                           ? job.config.procs * job.config.frames_per_proc /
                                 (st.collect_seconds + st.update_seconds)
                           : 0;
    TrainProgress progress;
    progress.frames = st.frames;
    progress.updates = st.updates;
    progress.imitation = st.imitation;
    progress.episodes = st.episodes;
    if (st.episodes > 0) {
      progress.train_return_mean = st.return_sum / st.episodes;
      progress.train_success = static_cast<double>(st.successes) / st.episodes;
    }
    progress.policy_loss = st.imitation ? st.bc_loss : st.policy_loss;
    progress.value_loss = st.value_loss;
    progress.entropy = st.entropy;
    progress.frames_per_second = fps;
    if (job.log_every > 0 && st.updates % job.log_every == 0) {
      std::string line = "[" + job.name + (st.imitation ? " bc" : " ppo") + "] frames " +
                         std::to_string(st.frames) + " upd " + std::to_string(st.updates) +
                         " fps " + fmt(fps, 0) + " wall " + fmt(wall, 0) + "s | ep " +
                         std::to_string(st.episodes);
      if (st.episodes > 0) {
        line += " ret " + fmt(st.return_sum / st.episodes, 3) + " succ " +
                fmt(static_cast<double>(st.successes) / st.episodes, 3);
      }
      if (st.imitation) {
        line += " | ce " + fmt(st.bc_loss, 4) + " acc " + fmt(st.bc_accuracy, 3) + " beta " +
                fmt(st.beta, 2);
      } else {
        line += " | pol " + fmt(st.policy_loss, 4);
      }
      line += " val " + fmt(st.value_loss, 4) + " ent " + fmt(st.entropy, 3) + " gn " +
              fmt(st.grad_norm, 3);
      if (root) std::fprintf(stderr, "%s\n", line.c_str());
    }
    const bool last = trainer.frames() >= job.frames;
    const double train_success =
        st.episodes > 0 ? static_cast<double>(st.successes) / st.episodes : 0.0;
    const bool slot = st.updates % job.eval_every == 0;
    const bool gated = train_success >= job.eval_gate || st.updates % (4 * job.eval_every) == 0;
    if ((slot && gated) || last) {
      const EvalResult ev =
          evaluate(model, vocab, job.config.level, job.eval_episodes, job.config.seed);
      const double fps = (trainer.frames() - frames_at_eval) / std::max(1e-9, wall - secs_at_eval);
      csv << trainer.frames() << ',' << fmt(ev.return_mean, 5) << ',' << fmt(ev.return_std, 5)
          << ',' << fmt(ev.success_rate, 4) << ',' << fmt(pol / since_eval, 5) << ','
          << fmt(val / since_eval, 5) << ',' << fmt(ent / since_eval, 5) << ',' << fmt(fps, 1)
          << ',' << fmt(train_episodes > 0 ? train_return_sum / train_episodes : 0.0, 5) << ','
          << fmt(train_episodes > 0 ? static_cast<double>(train_successes) / train_episodes : 0.0,
                 4)
          << '\n';
      csv.flush();
      pol = val = ent = 0;
      since_eval = 0;
      train_return_sum = 0, train_episodes = train_successes = 0;
      frames_at_eval = trainer.frames();
      secs_at_eval = wall;
      if (root)
        std::fprintf(stderr, "[%s eval] frames %lld success %.3f return %.3f +- %.3f steps %.1f\n",
                     job.name.c_str(), static_cast<long long>(trainer.frames()), ev.success_rate,
                     ev.return_mean, ev.return_std, ev.steps_mean);
      progress.evaluated = true;
      progress.eval = ev;
      if (ev.success_rate > best_success ||
          (ev.success_rate == best_success && ev.return_mean > best_return)) {
        best_success = ev.success_rate;
        best_return = ev.return_mean;
        best_frames = trainer.frames();
        Metadata m = base_meta();
        m["eval_success"] = fmt(ev.success_rate, 4);
        m["eval_return"] = fmt(ev.return_mean, 4);
        m["eval_episodes"] = std::to_string(ev.episodes);
        if (root) save_checkpoint(best_path, model, vocab, m);
      }
      if (job.target_success > 0.0 && ev.success_rate >= job.target_success) {
        const EvalResult conf =
            evaluate(model, vocab, job.config.level, job.confirm_episodes, job.config.seed + 1000);
        if (root)
          std::fprintf(stderr, "[%s confirm] %d episodes: success %.4f return %.4f\n",
                       job.name.c_str(), conf.episodes, conf.success_rate, conf.return_mean);
        Metadata confirmed = base_meta();
        confirmed["eval_success"] = fmt(conf.success_rate, 4);
        confirmed["eval_return"] = fmt(conf.return_mean, 4);
        confirmed["eval_episodes"] = std::to_string(conf.episodes);
        if (conf.success_rate > best_confirmed) {
          best_confirmed = conf.success_rate;
          if (root) save_checkpoint(confirmed_path, model, vocab, confirmed);
        }
        if (conf.success_rate >= job.target_success) {
          best_success = conf.success_rate;
          best_return = conf.return_mean;
          best_frames = trainer.frames();
          if (root) {
            save_checkpoint(best_path, model, vocab, confirmed);
            save_checkpoint(final_path, model, vocab, confirmed);
          }
          status = "done";
          save_state();
          if (root)
            std::fprintf(stderr, "[%s] target reached: %s\n", job.name.c_str(), final_path.c_str());
          progress.checkpoint = state_path;
          if (job.on_progress) job.on_progress(progress);
          return 0;
        }
      }
    }
    // Process 0's clock decides the checkpoints; a stop on any process stops them all.
    double flags[2] = {
        root && std::chrono::duration<double>(std::chrono::steady_clock::now() - last_ckpt)
                        .count() >= job.checkpoint_seconds
            ? 1.0
            : 0.0,
        job.cancel && job.cancel->load() ? 1.0 : 0.0};
    comm->sum(flags);
    const bool cancelled = flags[1] > 0.0;
    if (cancelled || flags[0] > 0.0) {
      save_state();
      last_ckpt = std::chrono::steady_clock::now();
      progress.checkpoint = state_path;
    }
    if (job.on_progress) job.on_progress(progress);
    if (cancelled && !last) {
      if (root)
        std::fprintf(stderr, "[%s] cancelled at %lld frames; state saved\n", job.name.c_str(),
                     static_cast<long long>(trainer.frames()));
      return kTrainingCancelled;
    }
  }
  status = "done";
  save_state();
  if (root && std::filesystem::exists(best_path)) {
    base::copy_file_atomically(best_path, final_path);
  }
  if (root)
    std::fprintf(stderr, "[%s] frame budget spent; best success %.3f at %lld frames\n",
                 job.name.c_str(), best_success, static_cast<long long>(best_frames));
  return 0;
}

}  // namespace vlmhrl::skills
