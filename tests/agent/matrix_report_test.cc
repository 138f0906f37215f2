// The generated paper comparison: Average-of-Polylines at fixed frame counts over the runs that
// reach them (never extrapolated), the findings' verdicts from the numbers, and a byte-for-byte
// identical file when generated twice.
#include "vlmhrl/agent/matrix_report.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

namespace vlmhrl::agent {
namespace {

namespace fs = std::filesystem;

// A run whose greedy return is `slope` * frames / 1M, evaluated every 250k frames up to `last`.
void write_run(const fs::path& dir, double slope, int last) {
  fs::create_directories(dir);
  std::ofstream f(dir / "eval.csv");
  f << "frames,return_mean,return_std,success_rate,policy_loss,value_loss,entropy,fps,"
       "train_return,train_success,eval_subgoals,eval_frames,capacity_hits_train,"
       "capacity_hits_eval\n";
  for (int x = 0; x <= last; x += 250'000) {
    const double r = slope * x / 1e6;
    f << x << "," << r << ",0," << r << ",0,0,0,300," << r << "," << r << ",2,10,"
      << (x > 0 ? 1 : 0) << ",0\n";
  }
}

std::string read(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

TEST(MatrixReport, AveragesOverTheRunsThatReachAPointAndSaysWhatIsMeasurable) {
  const fs::path root =
      fs::temp_directory_path() / ("vlmhrl_report_test_" + std::to_string(::getpid()));
  fs::remove_all(root);
  const fs::path res = root / "results" / "matrix";
  const std::string lv = "DiscoverHiddenBallBlueBoxR2";
  write_run(res / lv / "hrl-abstract-runbn" / "s1", 0.8, 1'000'000);
  write_run(res / lv / "hrl-abstract-runbn" / "s2", 0.6, 500'000);  // stopped at 500k
  write_run(res / lv / "baseline" / "s1", 0.2, 1'000'000);
  write_run(res / lv / "hrl-abstract-runbn-tuneall" / "s1", 0.8, 250'000);
  write_run(res / lv / "hrl-abstract-runbn-frozenall" / "s1", 0.5, 250'000);

  const MatrixResults r = read_matrix_results(res);
  const auto& hrl = r.at(lv).at("hrl-abstract-runbn");
  ASSERT_EQ(hrl.size(), 2u);
  EXPECT_EQ(hrl[0].capacity_hits, 4);
  // At 500k both runs count: mean (0.4 + 0.3) / 2, standard error |0.4 - 0.3| / 2.
  const PointStat at500 = stat_at(hrl, 500'000, &MatrixRun::ret);
  EXPECT_EQ(at500.n, 2);
  EXPECT_NEAR(at500.mean, 0.35, 1e-9);
  EXPECT_NEAR(at500.stderr_of_mean, 0.05, 1e-9);
  // At 1M only the run that got there.
  const PointStat at1m = stat_at(hrl, 1'000'000, &MatrixRun::ret);
  EXPECT_EQ(at1m.n, 1);
  EXPECT_NEAR(at1m.mean, 0.8, 1e-9);
  // Interpolated between evaluations.
  EXPECT_NEAR(stat_at(hrl, 375'000, &MatrixRun::ret).mean, (0.3 + 0.225) / 2, 1e-9);
  // The grid stops where the shortest run ends.
  std::vector<Polyline> curves = {hrl[0].ret, hrl[1].ret};
  const MeanCurve m = average_on_grid(curves, 0, 1e6, 201);
  EXPECT_DOUBLE_EQ(m.x.back(), 500'000);

  ReportOptions o;
  o.results_dir = res;
  o.out_md = root / "results" / "paper-comparison.md";
  const auto figures = write_matrix_report(o);
  // HRL vs baseline (greedy and sampled training return); no full history to compare with.
  ASSERT_EQ(figures.size(), 3u);  // ... and the LM modes
  const std::string md = read(o.out_md);
  EXPECT_NE(md.find("0.350 ± 0.050 (2)"), std::string::npos);
  EXPECT_NE(md.find("**1. VLM-HRL beats"), std::string::npos);
  // The stability table: seed 1's five evaluations and seed 2's three, no falls. Seed 1 reaches
  // the 0.2 floor at 250k, so its lowest after is 0.4 at 500k; seed 2 reaches it at its last.
  EXPECT_NE(
      md.find("| DiscoverHiddenBallBlueBoxR2 | hrl-abstract-runbn | 2 | 8 | 0 | 0 | 0.400 (1) |"),
      std::string::npos);
  EXPECT_NE(md.find("Not measurable here yet: 1 of the 3 levels has"), std::string::npos);
  EXPECT_NE(md.find("no level has both abstract and full runs"), std::string::npos);
  // One seed a side: the numbers, and no verdict.
  EXPECT_NE(md.find("No verdict yet: measured on 1 level(s), but with fewer than two seeds"),
            std::string::npos);
  // Generated again: the same bytes, figures included.
  const std::string png = read(figures[0]);
  write_matrix_report(o);
  EXPECT_EQ(read(o.out_md), md);
  EXPECT_EQ(read(figures[0]), png);
}

}  // namespace
}  // namespace vlmhrl::agent
