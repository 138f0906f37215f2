#include "sweep.h"

#include <signal.h>
#include <sys/file.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <fcntl.h>
#include <algorithm>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <ctime>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>
#include <stdexcept>
#include <thread>
#include <vector>

#include "vlmhrl/agent/digest.h"
#include "vlmhrl/agent/host.h"
#include "vlmhrl/agent/matrix.h"
#include "vlmhrl/agent/trainer.h"
#include "vlmhrl/base/atomic_file.h"
#include "vlmhrl/base/build_revision.h"
#include "vlmhrl/skills/trainer.h"

namespace vlmhrl::agent {

namespace {

namespace fs = std::filesystem;
using nlohmann::json;

volatile std::sig_atomic_t g_stop = 0;
void on_signal(int) {
  g_stop = 1;
}

std::string read_file(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

void write_atomically(const fs::path& p, const std::string& text) {
  fs::create_directories(p.parent_path());
  base::write_file_atomically(p, text);
}

std::string now_utc() {
  const std::time_t t = std::time(nullptr);
  char buf[32];
  std::strftime(buf, sizeof(buf), "%Y-%m-%dT%H:%M:%SZ", std::gmtime(&t));
  return buf;
}

void say(const std::string& line) {
  std::fprintf(stderr, "[sweep %s] %s\n", now_utc().c_str(), line.c_str());
}

std::string command_output(const std::string& cmd) {
  std::string out;
  if (FILE* p = popen(cmd.c_str(), "r")) {
    char buf[256];
    while (fgets(buf, sizeof(buf), p)) out += buf;
    pclose(p);
  }
  while (!out.empty() && (out.back() == '\n' || out.back() == ' ')) out.pop_back();
  return out;
}

std::string source_revision() {
  const std::string rev = command_output("git rev-parse HEAD 2>/dev/null");
  if (rev.empty()) return "unknown";
  const bool dirty =
      !command_output("git status --porcelain --untracked-files=no 2>/dev/null").empty();
  return dirty ? rev + "-dirty" : rev;
}

std::string flag(const std::vector<std::string>& args, const std::string& name,
                 const std::string& fallback) {
  for (size_t i = 0; i + 1 < args.size(); ++i)
    if (args[i] == name) return args[i + 1];
  return fallback;
}

// The settings a reader of the results needs, read off the command line (trainer defaults
// where a flag is absent).
json describe_cell(const MatrixCell& cell, const std::string& trainer) {
  json d;
  d["level"] = cell.level;
  d["seed"] = cell.seed;
  d["frames"] = cell.frames;
  if (trainer == "hrl") {
    const HrlTrainConfig def;  // the trainer's defaults where a flag is absent
    const auto num = [&](const char* name, double fallback) {
      const std::string v = flag(cell.args, name, "");
      return v.empty() ? fallback : std::stod(v);
    };
    d["preset"] = flag(cell.args, "--lm", def.lm_preset);
    d["history"] = flag(cell.args, "--history", "abstract");
    d["lm_mode"] = flag(cell.args, "--lm-mode", "random-init");
    d["lr"] = num("--lr", def.lr);
    d["bn"] = flag(cell.args, "--bn", "running");
    d["entropy_coef"] = num("--entropy-coef", def.ppo.loss.entropy_coef);
    d["clip_eps"] = num("--clip-eps", def.ppo.loss.clip_eps);
    d["budget"] = static_cast<int>(num("--budget", def.rollout.skill_budget));
    const std::string skills = flag(cell.args, "--skills", def.skills);
    json sk = json::object();
    if (skills == "pretrained") {
      const fs::path dir = flag(cell.args, "--skills-dir", "skills/pretrained");
      if (fs::is_directory(dir))
        for (const auto& e : fs::directory_iterator(dir))
          if (e.path().extension() == ".safetensors")
            sk[e.path().filename().string()] = sha256_file(e.path());
      d["skills_dir"] = dir.string();
    }
    d["skills"] = skills;
    d["skill_checksums_sha256"] = sk;
  } else {
    d["trainer"] = "primitive-action PPO on the skill network";
    const std::string lr = flag(cell.args, "--lr", "");
    d["lr"] = lr.empty() ? skills::TrainConfig{}.lr : std::stod(lr);
  }
  return d;
}

bool has_state(const MatrixCell& cell, const std::string& trainer) {
  return trainer == "hrl" ? fs::exists(cell.state_dir / "checkpoints" / "latest")
                          : fs::exists(cell.state_dir / "state.safetensors");
}

fs::path find_program(const fs::path& bin_dir, const std::string& program) {
  for (const fs::path& p :
       {bin_dir / program, bin_dir / ".." / "skills" / program, bin_dir / ".." / "agent" / program})
    if (fs::exists(p)) return fs::weakly_canonical(p);
  throw std::runtime_error("sweep: " + program + " not found next to " + bin_dir.string() +
                           " (pass --bin-dir)");
}

struct Running {
  pid_t pid = -1;
  size_t cell = 0;
  int lock_fd = -1;
};

class Sweep {
 public:
  explicit Sweep(const SweepOptions& o) : o_(o), matrix_(load_matrix(o.matrix_file)) {
    bin_dir_ = o.bin_dir.empty() ? fs::read_symlink("/proc/self/exe").parent_path() : o.bin_dir;
    jobs_ = o.jobs > 0 ? o.jobs : std::max(1u, std::thread::hardware_concurrency());
  }

  int run() {
    std::vector<size_t> todo;
    for (size_t i = 0; i < matrix_.cells.size(); ++i) {
      const MatrixCell& c = matrix_.cells[i];
      if (!o_.only.empty() && c.key().find(o_.only) == std::string::npos) continue;
      if (!o_.cell.empty() && c.key() != o_.cell) continue;
      const json cfg = read_config(c);
      const std::string status = cfg.value("status", "new");
      if (o_.dry_run) {
        const std::string f = missing_file(c);
        const std::string launch = join(launcher_of(c));
        std::printf("%-60s %-8s %8lld/%-8lld %s%s%s %s%s\n", c.key().c_str(), status.c_str(),
                    static_cast<long long>(cfg.value("frames_evaluated", int64_t{0})),
                    static_cast<long long>(c.frames), launch.c_str(), launch.empty() ? "" : " ",
                    c.program.c_str(), join(command_of(c, cfg)).c_str(),
                    f.empty() ? "" : ("  (needs " + f + ")").c_str());
        continue;
      }
      if (status == "done") continue;
      todo.push_back(i);
    }
    if (o_.dry_run) return 0;
    if (!o_.cell.empty() && todo.empty() && !any_cell_named(o_.cell)) {
      throw std::invalid_argument("--cell " + o_.cell + ": no such cell in " +
                                  o_.matrix_file.string() + " (--dry-run lists them)");
    }
    if (!o_.slurm_script.empty()) return write_slurm(todo);
    say(std::to_string(todo.size()) + " cells to run, " + std::to_string(jobs_) + " at a time");
    std::signal(SIGTERM, on_signal);
    std::signal(SIGINT, on_signal);
    size_t next = 0;
    int failures = 0;
    auto last_poll = std::chrono::steady_clock::now();
    while (true) {
      while (!g_stop && running_.size() < static_cast<size_t>(jobs_) && next < todo.size())
        start(todo[next++]);
      if (running_.empty()) break;
      failures += reap();
      if (g_stop) {
        say("stopping: SIGTERM to " + std::to_string(running_.size()) + " runs (they checkpoint)");
        for (const Running& r : running_) kill(r.pid, SIGTERM);
        for (int tick = 1; !running_.empty(); ++tick) {
          failures += reap();
          std::this_thread::sleep_for(std::chrono::milliseconds(200));
          // A run that was between fork and its own handler missed the first signal.
          if (tick % 50 == 0)
            for (const Running& r : running_) kill(r.pid, SIGTERM);
        }
        break;
      }
      if (std::chrono::duration<double>(std::chrono::steady_clock::now() - last_poll).count() >=
          o_.poll_seconds) {
        for (const Running& r : running_) publish(r.cell, "running");
        last_poll = std::chrono::steady_clock::now();
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(500));
    }
    say(failures ? std::to_string(failures) + " runs failed (see their log.txt)" : "finished");
    return failures ? 1 : 0;
  }

 private:
  json read_config(const MatrixCell& c) const {
    const fs::path p = c.results_dir / "config.json";
    if (!fs::exists(p)) return json::object();
    try {
      return json::parse(read_file(p));
    } catch (const std::exception& e) {
      throw std::runtime_error("sweep: " + p.string() + ": " + e.what());
    }
  }

  // A cell that already ran keeps the command its config.json holds.
  std::vector<std::string> command_of(const MatrixCell& c, const json& cfg) const {
    if (cfg.contains("args")) return cfg["args"].get<std::vector<std::string>>();
    return c.args;
  }

  static std::string join(const std::vector<std::string>& v) {
    std::string s;
    for (const auto& a : v) s += (s.empty() ? "" : " ") + a;
    return s;
  }

  const std::string& trainer_of(const MatrixCell& c) const {
    return matrix_.configs.at(c.config).trainer;
  }

  // The MPI launcher a cell's run starts under ({} for one process): HRL cells only, the
  // other trainers run on one process.
  std::vector<std::string> launcher_of(const MatrixCell& c) const {
    if (o_.mpi_processes <= 1 || trainer_of(c) != "hrl") return {};
    std::vector<std::string> l = {o_.mpiexec, "-np", std::to_string(o_.mpi_processes)};
    if (!o_.mpi_hostfile.empty()) {
      l.push_back("--hostfile");
      l.push_back(fs::absolute(o_.mpi_hostfile).string());
    }
    return l;
  }

  // The first file the cell's configuration needs and this machine lacks, or "".
  std::string missing_file(const MatrixCell& c) const {
    for (const auto& f : matrix_.configs.at(c.config).requires_files)
      if (!fs::exists(f)) return f;
    return "";
  }

  void start(size_t i) {
    const MatrixCell& c = matrix_.cells[i];
    if (const std::string f = missing_file(c); !f.empty()) {
      say(c.key() + ": skipped, it needs " + f);
      return;
    }
    // One runner per cell: another sweep (or a second session on a shared disk) may hold it.
    fs::create_directories(c.state_dir);
    // Close-on-exec: other cells' runs must not hold this lock; the child re-enables its own.
    const int lock_fd = open((c.state_dir / ".lock").c_str(), O_WRONLY | O_CREAT | O_CLOEXEC, 0644);
    if (lock_fd < 0 || flock(lock_fd, LOCK_EX | LOCK_NB) != 0) {
      if (lock_fd >= 0) close(lock_fd);
      say(c.key() + ": already running under another sweep, skipped");
      return;
    }
    json cfg = read_config(c);
    if (cfg.value("status", "") == "done") {
      close(lock_fd);
      return;
    }
    const std::vector<std::string> args = command_of(c, cfg);
    if (cfg.contains("args") && !has_state(c, trainer_of(c)) && restore_state(c)) {
      say(c.key() + ": restored its carried state from " + (c.results_dir / "state").string());
      cfg["restores"].push_back({{"at", now_utc()}});
    }
    if (cfg.contains("args") && !has_state(c, trainer_of(c))) {
      const int n = cfg.value("restarts_from_zero", 0) + 1;
      const fs::path lost = c.results_dir / ("eval-lost-" + std::to_string(n) + ".csv");
      if (fs::exists(c.results_dir / "eval.csv")) fs::rename(c.results_dir / "eval.csv", lost);
      // A curve left in the state folder (a run that died before its first checkpoint) must
      // not be continued by the new run.
      if (fs::exists(c.state_dir / "eval.csv"))
        fs::rename(c.state_dir / "eval.csv",
                   c.state_dir / ("eval-lost-" + std::to_string(n) + ".csv"));
      say(c.key() + ": its training state is lost (no checkpoint in " + c.state_dir.string() +
          "): restarting from frame 0 with its committed command; the earlier curve is " +
          lost.filename().string());
      cfg["restarts_from_zero"] = n;
      cfg["restarts"].push_back({{"at", now_utc()}, {"reason", "state lost"}});
    }
    const fs::path program = find_program(bin_dir_, c.program);
    cfg["config"] = c.config;
    cfg["describe"] = matrix_.configs.at(c.config).describe;
    cfg["program"] = c.program;
    cfg["args"] = args;
    cfg["command"] = c.program + " " + join(args);
    cfg["matrix_file"] = o_.matrix_file.string();
    MatrixCell ran = c;  // what the committed command runs, which may differ from the matrix
    ran.args = args;
    ran.frames = std::stoll(flag(args, "--frames", std::to_string(c.frames)));
    if (ran.frames != c.frames)
      say(c.key() + ": runs its committed budget of " + std::to_string(ran.frames) +
          " frames, not the matrix's " + std::to_string(c.frames));
    budgets_[i] = ran.frames;
    cfg["settings"] = describe_cell(ran, trainer_of(c));
    // Every segment of the run: the code and host it ran on. `revision` is the commit the
    // sweep's binaries were built from (the trainers are its siblings in bin_dir_, built
    // with it); `checkout` is what the working tree said when the segment started, which
    // differs when the binaries were built earlier (segments before 2026-12-21 21:40 UTC
    // recorded only the checkout, as their `revision`).
    const std::vector<std::string> launch = launcher_of(c);
    cfg["segments"].push_back({{"started", now_utc()},
                               {"revision", base::build_revision()},
                               {"checkout", source_revision()},
                               {"cpu_model", cpu_model()},
                               {"processes", launch.empty() ? 1 : o_.mpi_processes}});
    if (!launch.empty()) cfg["segments"].back()["launcher"] = join(launch);
    cfg["revision"] = cfg["segments"].front()["revision"];
    cfg["cpu_model"] = cfg["segments"].front()["cpu_model"];
    configs_[i] = cfg;
    write_config(i, "running");

    fs::create_directories(c.state_dir);
    const std::string log = (c.state_dir / "log.txt").string();
    // Signals stay blocked across fork: the child must not run our handler before execv.
    sigset_t block, old;
    sigemptyset(&block);
    sigaddset(&block, SIGTERM);
    sigaddset(&block, SIGINT);
    sigprocmask(SIG_BLOCK, &block, &old);
    const pid_t pid = fork();
    if (pid < 0) throw std::runtime_error("sweep: fork failed");
    if (pid == 0) {
      std::signal(SIGTERM, SIG_DFL);
      std::signal(SIGINT, SIG_DFL);
      sigprocmask(SIG_SETMASK, &old, nullptr);
      const int flags = fcntl(lock_fd, F_GETFD);
      if (flags >= 0) fcntl(lock_fd, F_SETFD, flags & ~FD_CLOEXEC);  // the run holds its cell
      setpgid(0, 0);
      if (setpriority(PRIO_PROCESS, 0, o_.nice) != 0) std::perror("setpriority");
      const int fd = open(log.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
      if (fd >= 0) {
        dup2(fd, 1);
        dup2(fd, 2);
        close(fd);
      }
      std::vector<char*> argv;
      for (const auto& a : launch) argv.push_back(const_cast<char*>(a.c_str()));
      const std::string prog = program.string();
      argv.push_back(const_cast<char*>(prog.c_str()));
      for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
      argv.push_back(nullptr);
      // The launcher is found on PATH; the trainers in bin_dir_.
      if (launch.empty())
        execv(prog.c_str(), argv.data());
      else
        execvp(argv[0], argv.data());
      std::perror(launch.empty() ? "execv" : "execvp (is Open MPI installed?)");
      _exit(127);
    }
    sigprocmask(SIG_SETMASK, &old, nullptr);
    running_.push_back({pid, i, lock_fd});
    say("started " + c.key() + " (pid " + std::to_string(pid) +
        "): " + (launch.empty() ? "" : join(launch) + " ") + c.program + " " + join(args));
  }

  const std::vector<std::string>& carried(const MatrixCell& c) const {
    return matrix_.configs.at(c.config).carry_state;
  }

  // A stopped run's carried files go to <results>/state/ (its eval.csv is already there).
  void carry_state(const MatrixCell& c) {
    if (carried(c).empty()) return;
    for (const auto& f : carried(c))
      if (fs::exists(c.state_dir / f))
        write_atomically(c.results_dir / "state" / f, read_file(c.state_dir / f));
    say(c.key() + ": state carried to " + (c.results_dir / "state").string() + " (commit it)");
  }

  // Puts carried files and the published eval.csv back into an empty state folder.
  bool restore_state(const MatrixCell& c) {
    if (carried(c).empty()) return false;
    for (const auto& f : carried(c))
      if (!fs::exists(c.results_dir / "state" / f)) return false;
    for (const auto& f : carried(c))
      write_atomically(c.state_dir / f, read_file(c.results_dir / "state" / f));
    if (fs::exists(c.results_dir / "eval.csv"))
      write_atomically(c.state_dir / "eval.csv", read_file(c.results_dir / "eval.csv"));
    return true;
  }

  // Copies the cell's eval.csv into its results folder and rewrites config.json; returns the
  // frames of its last evaluation.
  int64_t publish(size_t i, const std::string& status) {
    const MatrixCell& c = matrix_.cells[i];
    const fs::path src = c.state_dir / "eval.csv";
    int64_t frames = 0;
    if (fs::exists(src)) {
      const std::string csv = read_file(src);
      const fs::path dst = c.results_dir / "eval.csv";
      // A header alone (the frame-0 evaluation still running) is not published.
      const bool has_rows = std::count(csv.begin(), csv.end(), '\n') >= 2;
      if (has_rows && (!fs::exists(dst) || read_file(dst) != csv)) write_atomically(dst, csv);
      const size_t last = csv.find_last_of('\n', csv.size() >= 2 ? csv.size() - 2 : 0);
      if (last != std::string::npos && last + 1 < csv.size())
        frames = std::atoll(csv.c_str() + last + 1);
    }
    configs_[i]["frames_evaluated"] = frames;
    write_config(i, status);
    return frames;
  }

  void write_config(size_t i, const std::string& status) {
    json& cfg = configs_[i];
    cfg["status"] = status;
    cfg["updated"] = now_utc();
    write_atomically(matrix_.cells[i].results_dir / "config.json", cfg.dump(2) + "\n");
  }

  int reap() {
    int failures = 0;
    for (auto it = running_.begin(); it != running_.end();) {
      int st = 0;
      const pid_t r = waitpid(it->pid, &st, WNOHANG);
      if (r != it->pid) {
        ++it;
        continue;
      }
      const MatrixCell& c = matrix_.cells[it->cell];
      const bool ok = WIFEXITED(st) && WEXITSTATUS(st) == 0;
      // A run stopped by a signal checkpoints and exits 0 before its budget: not done. Its
      // last evaluation is at the budget when it finished.
      const bool finished = ok && publish(it->cell, "running") >= budgets_[it->cell];
      publish(it->cell, finished ? "done" : ok ? "stopped" : "failed");
      if (finished)
        fs::remove_all(c.results_dir / "state");
      else if (ok)
        carry_state(c);
      if (!ok) ++failures;
      say(c.key() + (finished ? ": done"
                     : ok     ? ": stopped"
                              : ": FAILED, see " + (c.state_dir / "log.txt").string()));
      close(it->lock_fd);
      it = running_.erase(it);
    }
    return failures;
  }

  SweepOptions o_;
  Matrix matrix_;
  fs::path bin_dir_;
  bool any_cell_named(const std::string& key) const {
    for (const MatrixCell& c : matrix_.cells)
      if (c.key() == key) return true;
    return false;
  }

  // One Slurm array task per cell of `todo`: each runs this sweep on its cell alone, so a
  // task resumes from the cell's state folder (which must be on a filesystem every node
  // sees) and a task whose cell is already done exits at once.
  int write_slurm(const std::vector<size_t>& todo) const {
    if (todo.empty()) {
      say("no cells left to run: nothing written");
      return 0;
    }
    const fs::path matrix = fs::absolute(o_.matrix_file);
    const fs::path state = fs::absolute(matrix_.state_dir);
    std::string cells;
    for (size_t i : todo) cells += "  " + matrix_.cells[i].key() + "\n";
    std::string text =
        "#!/bin/bash\n"
        "# Written by `vlmhrl-train sweep " +
        o_.matrix_file.string() + " --slurm " + o_.slurm_script.string() +
        "`: one array task per cell\n"
        "# not yet done, one core each. Submit with `sbatch " +
        o_.slurm_script.string() +
        "`; after a stop, submit it again: every task\n"
        "# resumes its cell from " +
        state.string() +
        " (shared by the nodes), and a finished cell's task exits at once.\n"
        "#SBATCH --job-name=vlmhrl-matrix\n"
        "#SBATCH --array=0-" +
        std::to_string(todo.size() - 1) +
        "\n"
        "#SBATCH --cpus-per-task=1\n"
        "#SBATCH --ntasks=" +
        std::to_string(std::max(1, o_.mpi_processes)) +
        "\n"
        "#SBATCH --time=" +
        o_.slurm_time +
        "\n"
        "#SBATCH --output=" +
        (state / "slurm-%A_%a.log").string() +
        "\n"
        "set -euo pipefail\n"
        "cells=(\n" +
        cells +
        ")\n"
        "cd " +
        fs::current_path().string() +
        "\n"
        "exec " +
        (bin_dir_ / "vlmhrl-train").string() + " sweep " + matrix.string() +
        " --jobs 1 --nice 0 --bin-dir " + bin_dir_.string() + mpi_flags() +
        " --cell \"${cells[$SLURM_ARRAY_TASK_ID]}\"\n";
    base::write_file_atomically(o_.slurm_script, text);
    fs::permissions(o_.slurm_script, fs::perms::owner_exec | fs::perms::group_exec,
                    fs::perm_options::add);
    say("wrote " + o_.slurm_script.string() + ": " + std::to_string(todo.size()) + " array tasks");
    return 0;
  }

  // The sweep's MPI flags, for the Slurm tasks' own sweeps.
  std::string mpi_flags() const {
    if (o_.mpi_processes <= 1) return "";
    std::string f =
        " --mpi-processes " + std::to_string(o_.mpi_processes) + " --mpiexec " + o_.mpiexec;
    if (!o_.mpi_hostfile.empty()) f += " --mpi-hostfile " + fs::absolute(o_.mpi_hostfile).string();
    return f;
  }

  int jobs_ = 1;
  std::vector<Running> running_;
  std::map<size_t, json> configs_;
  std::map<size_t, int64_t> budgets_;  // the frames each started cell's command trains
};

}  // namespace

int run_sweep(const SweepOptions& options) {
  return Sweep(options).run();
}

}  // namespace vlmhrl::agent
