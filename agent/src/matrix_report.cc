#include "vlmhrl/agent/matrix_report.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <stdexcept>

#include "vlmhrl/agent/run_stability.h"
#include "vlmhrl/base/atomic_file.h"

namespace vlmhrl::agent {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

// The configurations each comparison reads, in order of preference: the authors' settings
// first, ours (running-statistics BatchNorm, dropout 0) next.
const std::vector<std::string> kAbstract = {"hrl-abstract", "hrl-abstract-runbn"};
const std::vector<std::string> kFull = {"hrl-full", "hrl-full-runbn"};
const std::vector<std::string> kTuneAll = {"hrl-abstract-tuneall", "hrl-abstract-runbn-tuneall"};
const std::vector<std::string> kFrozenAll = {"hrl-abstract-frozenall",
                                             "hrl-abstract-runbn-frozenall"};
const std::string kBaseline = "baseline";

// Our configuration and a paper value's configuration are the same experiment when they are
// in one preference list (the paper's runs are the authors' settings).
bool same_experiment(const std::string& ours, const std::string& paper) {
  if (ours == paper) return true;
  for (const auto* family : {&kAbstract, &kFull, &kTuneAll, &kFrozenAll}) {
    const bool a = std::find(family->begin(), family->end(), ours) != family->end();
    const bool b = std::find(family->begin(), family->end(), paper) != family->end();
    if (a && b) return true;
  }
  return false;
}

std::string fmt(const char* f, double v) {
  char b[64];
  std::snprintf(b, sizeof(b), f, v);
  return b;
}

std::string frames_label(double x) {
  if (x >= 1e6 && std::fmod(x, 1e6) == 0) return fmt("%.0fM", x / 1e6);
  return fmt("%.0fk", x / 1e3);
}

const std::vector<MatrixRun>* find_runs(const std::map<std::string, std::vector<MatrixRun>>& by,
                                        const std::vector<std::string>& names,
                                        std::string* chosen = nullptr) {
  for (const auto& n : names) {
    const auto it = by.find(n);
    if (it != by.end() && !it->second.empty()) {
      if (chosen) *chosen = n;
      return &it->second;
    }
  }
  return nullptr;
}

std::string cell(const PointStat& s, int prec = 3) {
  if (s.n == 0) return "-";
  const std::string f = "%." + std::to_string(prec) + "f";
  // One run has no standard error.
  return fmt(f.c_str(), s.mean) + (s.n > 1 ? " ± " + fmt(f.c_str(), s.stderr_of_mean) : "") + " (" +
         std::to_string(s.n) + ")";
}

struct PaperValue {
  std::string level, config, metric, where;
  double frames = 0, value = 0;
};

std::vector<PaperValue> read_paper_values(const fs::path& p, std::vector<std::string>& notes,
                                          std::string& source) {
  std::vector<PaperValue> out;
  if (p.empty() || !fs::exists(p)) return out;
  std::ifstream f(p);
  const json j = json::parse(f);
  source = j.value("source", "");
  for (const auto& n : j.value("notes", json::array())) notes.push_back(n.get<std::string>());
  for (const auto& v : j.value("values", json::array())) {
    PaperValue pv;
    pv.level = v.value("level", "");
    pv.config = v.value("config", "");
    pv.metric = v.value("metric", "return");
    pv.where = v.value("where", "");
    pv.frames = v.value("frames", 0.0);
    pv.value = v.value("value", 0.0);
    out.push_back(pv);
  }
  return out;
}

// A comparison's verdict at the largest checkpoint both sides reach.
struct Versus {
  double x = 0;
  PointStat a, b;
  bool measurable() const { return a.n > 0 && b.n > 0; }
};

Versus versus(const std::vector<MatrixRun>* a, const std::vector<MatrixRun>* b,
              const std::vector<double>& checkpoints) {
  Versus v;
  if (!a || !b) return v;
  for (double x : checkpoints) {
    const PointStat sa = stat_at(*a, x, &MatrixRun::ret), sb = stat_at(*b, x, &MatrixRun::ret);
    if (sa.n > 0 && sb.n > 0) v = {x, sa, sb};
  }
  return v;
}

// Below the paper's checkpoints: the largest frame count every run of both sides reaches.
Versus interim(const std::vector<MatrixRun>* a, const std::vector<MatrixRun>* b) {
  Versus v;
  if (!a || !b) return v;
  double x = 1e300;
  for (const auto* side : {a, b})
    for (const MatrixRun& r : *side) x = std::min(x, r.last_frames);
  if (!(x > 0)) return v;
  v = {x, stat_at(*a, x, &MatrixRun::ret), stat_at(*b, x, &MatrixRun::ret)};
  return v;
}

// A verdict needs two seeds a side (one seed has no standard error).
bool enough_seeds(const Versus& v) {
  return v.a.n >= 2 && v.b.n >= 2;
}

// The verdict sentence of a finding measured on `measured` levels, `seeded` of them with two or
// more seeds a side, `holds` of those agreeing with the paper.
std::string verdict(int measured, int seeded, int holds, const std::string& not_measurable) {
  if (measured == 0) return "Not measurable here yet: " + not_measurable;
  if (seeded == 0)
    return "No verdict yet: measured on " + std::to_string(measured) +
           " level(s), but with fewer than two seeds a side.";
  // "Not reproduced on 2 of 3" read as failing on two: name what holds.
  return std::string(holds == seeded ? "Reproduced" : "Not reproduced") + ": it holds on " +
         std::to_string(holds) + " of " + std::to_string(seeded) +
         " level(s) with two or more seeds a side.";
}

double mean_fps(const std::vector<MatrixRun>& runs) {
  double f = 0;
  for (const MatrixRun& r : runs) f += r.mean_fps / static_cast<double>(runs.size());
  return f;
}

}  // namespace

MatrixResults read_matrix_results(const fs::path& results_dir, std::vector<std::string>* skipped) {
  MatrixResults r;
  if (!fs::is_directory(results_dir))
    throw std::runtime_error("report: no results folder " + results_dir.string());
  std::vector<fs::path> csvs;
  for (const auto& e : fs::recursive_directory_iterator(results_dir))
    if (e.path().filename() == "eval.csv") csvs.push_back(e.path());
  std::sort(csvs.begin(), csvs.end());
  for (const fs::path& csv : csvs) {
    const fs::path seed_dir = csv.parent_path();
    const std::string s = seed_dir.filename().string();
    if (s.size() < 2 || s[0] != 's') continue;
    const std::string config = seed_dir.parent_path().filename().string();
    const std::string level = seed_dir.parent_path().parent_path().filename().string();
    MatrixRun run;
    run.seed = std::stoi(s.substr(1));
    try {
      run.ret = read_csv_polyline(csv, "frames", "return_mean");
      run.success = read_csv_polyline(csv, "frames", "success_rate");
    } catch (const std::runtime_error& e) {
      if (skipped) skipped->push_back(csv.string() + ": " + e.what());
      continue;
    }
    try {
      run.train_return = read_csv_polyline(csv, "frames", "train_return");
    } catch (const std::runtime_error&) {
      // Written before the training return was logged.
    }
    // The frame-0 row has no training episodes behind it.
    if (run.train_return.x.size() > 1 && run.train_return.x.front() == 0) {
      run.train_return.x.erase(run.train_return.x.begin());
      run.train_return.y.erase(run.train_return.y.begin());
    }
    run.last_frames = run.ret.x.back();
    const Polyline fps = read_csv_polyline(csv, "frames", "fps");
    double sum = 0;
    int n = 0;
    for (size_t i = 0; i < fps.x.size(); ++i)
      if (fps.x[i] > 0) sum += fps.y[i], ++n;
    run.mean_fps = n > 0 ? sum / n : 0.0;
    try {
      const Polyline hits = read_csv_polyline(csv, "frames", "capacity_hits_train");
      for (double h : hits.y) run.capacity_hits += static_cast<long long>(h);
    } catch (const std::runtime_error&) {
      // The baseline has no capacity.
    }
    r[level][config].push_back(std::move(run));
  }
  for (auto& [level, by] : r)
    for (auto& [config, runs] : by)
      std::sort(runs.begin(), runs.end(),
                [](const MatrixRun& a, const MatrixRun& b) { return a.seed < b.seed; });
  return r;
}

PointStat stat_at(const std::vector<MatrixRun>& runs, double x, Polyline MatrixRun::*which) {
  std::vector<double> v;
  for (const MatrixRun& r : runs) {
    const Polyline& p = r.*which;
    if (!p.x.empty() && p.x.back() >= x && p.x.front() <= x) v.push_back(interpolate(p, x));
  }
  PointStat s;
  s.n = static_cast<int>(v.size());
  if (s.n == 0) return s;
  for (double y : v) s.mean += y;
  s.mean /= s.n;
  if (s.n > 1) {
    double ss = 0;
    for (double y : v) ss += (y - s.mean) * (y - s.mean);
    s.stderr_of_mean = std::sqrt(ss / (s.n - 1)) / std::sqrt(static_cast<double>(s.n));
  }
  return s;
}

MeanCurve average_on_grid(const std::vector<Polyline>& curves, double x_min, double x_max,
                          int points) {
  if (curves.empty()) throw std::invalid_argument("average_on_grid: no curves");
  if (points < 2 || !(x_max > x_min)) throw std::invalid_argument("average_on_grid: bad grid");
  double begin = x_min, end = x_max;
  for (const Polyline& c : curves)
    begin = std::max(begin, c.x.front()), end = std::min(end, c.x.back());
  MeanCurve m;
  m.seeds = static_cast<int>(curves.size());
  // Seeds that run past the grid's end do not make the mean stop early.
  const double longest = std::min(longest_end_past(curves, end), x_max);
  m.longest_seed_end = longest > end + 1e-9 * std::max(1.0, std::abs(end)) ? longest : 0.0;
  const double step = (x_max - x_min) / (points - 1);
  for (int i = 0; i < points; ++i) {
    const double x = x_min + step * i;
    if (x > end + 1e-9) break;
    if (x < begin - 1e-9) continue;
    double sum = 0, ss = 0;
    for (const Polyline& c : curves) sum += interpolate(c, x);
    const double mean = sum / curves.size();
    for (const Polyline& c : curves) ss += (interpolate(c, x) - mean) * (interpolate(c, x) - mean);
    m.x.push_back(x);
    m.mean.push_back(mean);
    m.stderr_of_mean.push_back(curves.size() > 1 ? std::sqrt(ss / (curves.size() - 1)) /
                                                       std::sqrt(double(curves.size()))
                                                 : 0.0);
  }
  return m;
}

std::vector<fs::path> write_matrix_report(const ReportOptions& o) {
  std::vector<std::string> skipped;
  const MatrixResults results = read_matrix_results(o.results_dir, &skipped);
  const fs::path paper_path =
      !o.paper_values.empty() ? o.paper_values : o.results_dir.parent_path() / "paper-values.json";
  std::vector<std::string> paper_notes;
  std::string paper_source;
  const std::vector<PaperValue> paper = read_paper_values(paper_path, paper_notes, paper_source);
  const fs::path fig_dir = o.out_md.parent_path() / "figures";
  fs::create_directories(fig_dir);
  std::vector<fs::path> figures;
  std::ostringstream md;

  auto series = [&](const std::string& config, const std::vector<MatrixRun>& runs,
                    Polyline MatrixRun::*which) {
    // Runs with fewer than two points (just started) draw nothing.
    std::vector<Polyline> curves;
    for (const MatrixRun& r : runs)
      if ((r.*which).x.size() >= 2) curves.push_back(r.*which);
    // plot_curves_png counts the seeds in the legend.
    return curves.empty() ? PlotSeries{config, MeanCurve{}}
                          : PlotSeries{config, average_on_grid(curves, 0.0, o.x_max, o.points)};
  };
  // The greedy evaluation return, or (`train`) the sampled training return, the paper's.
  auto figure = [&](const std::string& level, const std::string& what, const std::string& title,
                    const std::vector<std::pair<std::string, const std::vector<MatrixRun>*>>& s,
                    bool train = false) -> std::string {
    std::vector<PlotSeries> plotted;
    for (const auto& [name, runs] : s)
      if (runs) {
        PlotSeries ps = series(name, *runs, train ? &MatrixRun::train_return : &MatrixRun::ret);
        if (ps.curve.x.size() >= 2) plotted.push_back(std::move(ps));
      }
    if (plotted.size() < 2) return "";
    const fs::path png = fig_dir / (level + "-" + what + ".png");
    plot_curves_png(png, plotted, level + ": " + title, "frames (primitive steps)",
                    train ? "sampled training return (the paper's curves)"
                          : "greedy evaluation return (100 episodes)");
    figures.push_back(png);
    return "figures/" + png.filename().string();
  };

  md << "# The paper's three findings: our research matrix beside the paper\n\n"
     << "Generated by `vlmhrl-train report " << o.results_dir.string()
     << "` from the committed CSVs alone (do not edit by hand; rerunning the command gives the "
        "same file). The runs are listed in `docs/results/matrix.json` and run with "
        "`vlmhrl-train sweep docs/results/matrix.json`; each run's folder holds its `eval.csv` "
        "and a `config.json` with the exact command, revision, settings, skill checksums and "
        "CPU.\n\n"
     << "**How to read the numbers.** A run's curve is its greedy evaluation return (100 fixed "
        "evaluation episodes, raw environment return) against primitive steps (frames). Seeds "
        "are merged by Average-of-Polylines (the paper's Appendix E): every run is linearly "
        "interpolated on a common grid of "
     << o.points << " evenly spaced points over [0, " << frames_label(o.x_max)
     << "] frames; at each point the mean over runs and the standard error (sample standard "
        "deviation / sqrt(n)) are taken. No run is extrapolated: a point a run has not reached "
        "leaves that run out, so a table cell reads `mean ± standard error (n runs)` (no error "
        "for one run) and `-` means no run got there yet. In the figures the line is the mean and "
        "the shaded band "
        "is ±1 standard error; the legend counts the seeds, and a curve ends where its shortest "
        "run ends.\n\n";

  for (const auto& why : skipped) md << "Skipped (unreadable): `" << why << "`\n\n";

  // ---- runs ----
  md << "## Runs\n\n| level | config | seeds | frames reached | training frames/s (mean) | "
        "episodes cut at capacity |\n|---|---|---|---|---|---|\n";
  for (const auto& [level, by] : results)
    for (const auto& [config, runs] : by) {
      std::string seeds;
      double lo = 1e300, hi = 0;
      long long hits = 0;
      for (const MatrixRun& r : runs) {
        seeds += (seeds.empty() ? "" : ", ") + std::to_string(r.seed);
        lo = std::min(lo, r.last_frames), hi = std::max(hi, r.last_frames);
        hits += r.capacity_hits;
      }
      md << "| " << level << " | " << config << " | " << seeds << " | "
         << (lo == hi ? fmt("%.0f", lo) : fmt("%.0f", lo) + " - " + fmt("%.0f", hi)) << " | "
         << fmt("%.0f", mean_fps(runs)) << " | "
         << (config == kBaseline ? "n/a"
             : hits > 0          ? std::to_string(hits) + " (scored 0; see the runs' logs)"
                                 : "0")
         << " |\n";
    }
  md << "\nTraining frames per second are wall-clock figures of a shared 2-core machine (two "
        "runs at a time, plus builds): read them as a rough cost, compare them only within one "
        "table.\n\n";

  // ---- results at the checkpoints ----
  md << "## Greedy evaluation return and success at fixed frame counts\n\n";
  for (const auto& [level, by] : results) {
    md << "### " << level << "\n\n| config | metric |";
    for (double x : o.checkpoints) md << " " << frames_label(x) << " |";
    md << " paper |\n|---|---|";
    for (size_t i = 0; i < o.checkpoints.size(); ++i) md << "---|";
    md << "---|\n";
    for (const auto& [config, runs] : by) {
      for (int m = 0; m < 3; ++m) {
        Polyline MatrixRun::*which = m == 0   ? &MatrixRun::ret
                                     : m == 1 ? &MatrixRun::success
                                              : &MatrixRun::train_return;
        const char* metric = m == 0 ? "return" : m == 1 ? "success" : "train_return";
        md << "| " << config << " | "
           << (m == 0   ? "greedy return"
               : m == 1 ? "greedy success"
                        : "sampled training return")
           << " |";
        for (double x : o.checkpoints) md << " " << cell(stat_at(runs, x, which)) << " |";
        std::string pv;
        for (const PaperValue& p : paper)
          if (p.level == level && same_experiment(config, p.config) && p.metric == metric)
            pv += (pv.empty() ? "" : ", ") + fmt("%.2f", p.value) +
                  (p.where.find("figure") != std::string::npos ? "~" : "") + " @" +
                  frames_label(p.frames);
        md << " " << (pv.empty() ? "-" : pv) << " |\n";
      }
    }
    md << "\n";
  }
  md << "The paper column holds the paper's values for the same experiment (see the paper's "
        "values below: `~` marks a value read off a figure); they are sampled training returns, "
        "so they compare with the `sampled training return` rows.\n\n";
  if (!paper.empty()) {
    md << "## The paper's values\n\nSource: " << paper_source << "\n\n";
    for (const auto& n : paper_notes) md << "- " << n << "\n";
    md << "\n| level | config | metric | frames | value | where |\n|---|---|---|---|---|---|\n";
    for (const PaperValue& p : paper)
      md << "| " << p.level << " | " << p.config << " | " << p.metric << " | "
         << frames_label(p.frames) << " | " << fmt("%.3f", p.value) << " | " << p.where << " |\n";
    md << "\n";
  } else {
    md << "No paper values are recorded (`" << paper_path.string() << "` is absent).\n\n";
  }

  // ---- figures ----
  md << "## Figures\n\n";
  for (const auto& [level, by] : results) {
    std::vector<std::pair<std::string, const std::vector<MatrixRun>*>> hrl_vs_base;
    for (const auto& [config, runs] : by)
      if (config.starts_with("hrl-abstract") && config.find("tuneall") == std::string::npos &&
          config.find("frozenall") == std::string::npos)
        hrl_vs_base.emplace_back(config, &runs);
    std::string abs_name, full_name, tune_name, frozen_name;
    const auto* abs = find_runs(by, kAbstract, &abs_name);
    const auto* full = find_runs(by, kFull, &full_name);
    const auto* tune = find_runs(by, kTuneAll, &tune_name);
    const auto* frozen = find_runs(by, kFrozenAll, &frozen_name);
    const auto* base = find_runs(by, {kBaseline});
    hrl_vs_base.emplace_back(kBaseline, base);
    const std::string f1 =
        figure(level, "hrl-vs-baseline", "VLM-HRL vs primitive-action baseline", hrl_vs_base);
    const std::string f1t =
        figure(level, "hrl-vs-baseline-train", "VLM-HRL vs baseline, sampled training return",
               hrl_vs_base, true);
    const std::string f3 = figure(level, "abstract-vs-full", "abstract vs full history",
                                  {{abs_name, abs}, {full_name, full}});
    const std::string f2 =
        figure(level, "lm-modes", "RandomInit vs TuneAll vs FrozenAll",
               {{abs_name + " (RandomInit)", abs}, {tune_name, tune}, {frozen_name, frozen}});
    md << "### " << level << "\n\n";
    for (const auto& [f, what] : std::vector<std::pair<std::string, std::string>>{
             {f1, "HRL vs baseline"},
             {f1t, "HRL vs baseline, sampled training return"},
             {f3, "abstract vs full"},
             {f2, "LM modes"}})
      md << (f.empty() ? "- " + what + ": not enough runs yet for a comparison.\n"
                       : "![" + level + ": " + what + "](" + f + ")\n");
    md << "\n";
  }

  // ---- findings ----
  md << "## The three findings\n\n";
  {
    int measured = 0, above = 0;
    std::string detail, early;
    for (const auto& [level, by] : results) {
      std::string abs_name;
      const auto* ra = find_runs(by, kAbstract, &abs_name);
      const auto* rb = find_runs(by, {kBaseline});
      const Versus v = versus(ra, rb, o.checkpoints);
      if (!v.measurable()) {
        const Versus e = interim(ra, rb);
        if (e.measurable())
          early += " " + level + " at " + frames_label(e.x) + ": " + abs_name + " " + cell(e.a) +
                   " vs baseline " + cell(e.b) + ".";
        continue;
      }
      ++measured;
      above += v.a.mean > v.b.mean ? 1 : 0;
      detail += " " + level + " at " + frames_label(v.x) + ": " + abs_name + " " + cell(v.a) +
                " vs baseline " + cell(v.b) + ".";
    }
    md << "**1. VLM-HRL beats the primitive-action baseline on all three testing levels.** ";
    if (measured < 3)
      md << "Not measurable here yet: " << measured << " of the 3 levels "
         << (measured == 1 ? "has" : "have")
         << " both HRL and baseline runs at a common checkpoint.";
    else
      md << (above == 3 ? "Reproduced" : "Not reproduced") << " (" << above
         << " of 3 levels above the baseline at the largest checkpoint both reach).";
    md << detail;
    if (!early.empty())
      md << " Before the paper's checkpoints (the largest frame count all runs of both sides "
            "reach):"
         << early;
    md << "\n\n";
  }
  {
    int measured = 0, seeded = 0, holds = 0;
    std::string detail;
    for (const auto& [level, by] : results) {
      std::string a, t, f;
      const auto* ra = find_runs(by, kAbstract, &a);
      const auto* rt = find_runs(by, kTuneAll, &t);
      const auto* rf = find_runs(by, kFrozenAll, &f);
      const Versus at = versus(ra, rt, o.checkpoints), af = versus(ra, rf, o.checkpoints);
      if (!at.measurable() || !af.measurable()) continue;
      ++measured;
      if (enough_seeds(at) && enough_seeds(af)) {
        ++seeded;
        // TuneAll within the two standard errors of RandomInit; FrozenAll below by more.
        const bool tune_same =
            std::abs(at.b.mean - at.a.mean) <= at.a.stderr_of_mean + at.b.stderr_of_mean;
        const bool frozen_worse = af.b.mean + af.b.stderr_of_mean + af.a.stderr_of_mean < af.a.mean;
        holds += tune_same && frozen_worse ? 1 : 0;
      }
      detail += " " + level + " at " + frames_label(at.x) + ": RandomInit " + cell(at.a) +
                ", TuneAll " + cell(at.b) + "; at " + frames_label(af.x) + " FrozenAll " +
                cell(af.b) + ".";
    }
    md << "**2. A pretrained LM does not help (TuneAll ~ RandomInit, FrozenAll worse).** "
       << verdict(measured, seeded, holds,
                  "no level has RandomInit, TuneAll and FrozenAll runs at a common checkpoint.")
       << detail << "\n\n";
  }
  {
    int measured = 0, seeded = 0, at_least = 0;
    std::string detail;
    for (const auto& [level, by] : results) {
      std::string a, f;
      const auto* ra = find_runs(by, kAbstract, &a);
      const auto* rf = find_runs(by, kFull, &f);
      const Versus v = versus(ra, rf, o.checkpoints);
      if (!v.measurable()) continue;
      ++measured;
      // "At least as good": the abstract mean is not below the full one by more than the two
      // standard errors together.
      if (enough_seeds(v)) {
        ++seeded;
        at_least += v.a.mean + v.a.stderr_of_mean + v.b.stderr_of_mean >= v.b.mean ? 1 : 0;
      }
      detail += " " + level + " at " + frames_label(v.x) + ": abstract " + cell(v.a) + " vs full " +
                cell(v.b) + "; training " + fmt("%.0f", mean_fps(*ra)) + " vs " +
                fmt("%.0f", mean_fps(*rf)) + " frames/s.";
    }
    md << "**3. History abstraction helps (abstract at least as good as full, at a fraction of "
          "the cost).** "
       << verdict(measured, seeded, at_least,
                  "no level has both abstract and full runs at a common checkpoint.")
       << detail << "\n";
  }

  // ---- stability ----
  md << "\n## Stability\n\nFalls of the greedy evaluation, the stability item's measure: an "
        "evaluation has fallen when its return is below "
     << fmt("%.0f", 100 * kFallFraction)
     << "% of the best return before it in the same run, once that best reached "
     << fmt("%.1f", kFallFloor)
     << "; consecutive fallen evaluations are one fall. Summed over the seeds; the lowest "
        "return is the worst seed's over the evaluations after the one where its best first "
        "reached that floor, over the seeds with such evaluations (their number in brackets). The "
        "paper's setting is `hrl-abstract-runbn`; `-advnorm` and `-reward1` are the remedies run "
        "beside it.\n\n| level | config | seeds | evaluations | falls | evaluations fallen | "
        "lowest return after the floor |\n|---|---|---|---|---|---|---|\n";
  for (const auto& [level, by] : results) {
    for (const auto& [config, runs] : by) {
      int evaluations = 0, falls = 0, fallen = 0, counted = 0;
      double worst = 1e300;
      for (const MatrixRun& r : runs) {
        const RunStability st = run_stability(r.ret);
        evaluations += st.evaluations;
        falls += st.falls;
        fallen += st.fallen_evaluations;
        if (st.evaluations_after_floor > 0)
          worst = std::min(worst, st.worst_after_floor), ++counted;
      }
      md << "| " << level << " | " << config << " | " << runs.size() << " | " << evaluations
         << " | " << falls << " | " << fallen << " | "
         << (counted > 0 ? fmt("%.3f", worst) + " (" + std::to_string(counted) + ")" : "-")
         << " |\n";
    }
  }

  const std::string text = md.str();
  fs::create_directories(o.out_md.parent_path());
  base::write_file_atomically(o.out_md, text);
  return figures;
}

}  // namespace vlmhrl::agent
