// Average-of-Polylines on hand-made curves, CSV reading, and the PNG writer.
#include "vlmhrl/agent/plot.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

namespace vlmhrl::agent {
namespace {

namespace fs = std::filesystem;

TEST(AverageOfPolylines, InterpolatesOnACommonGridThenAverages) {
  // Seed A: y = x on [0, 10]; seed B: y = 2 at x = 0, 12 at x = 10 but sampled elsewhere.
  const Polyline a{{0, 10}, {0, 10}};
  const Polyline b{{0, 4, 10}, {2, 6, 12}};
  const MeanCurve m = average_of_polylines({a, b}, 11);
  ASSERT_EQ(m.x.size(), 11u);
  EXPECT_EQ(m.seeds, 2);
  for (size_t i = 0; i < m.x.size(); ++i) {
    const double x = static_cast<double>(i);
    EXPECT_DOUBLE_EQ(m.x[i], x);
    EXPECT_NEAR(m.mean[i], (x + x + 2) / 2, 1e-12);
    // Two values differing by 2: sample std sqrt(2), standard error sqrt(2)/sqrt(2) = 1.
    EXPECT_NEAR(m.stderr_of_mean[i], 1.0, 1e-12);
  }
}

TEST(AverageOfPolylines, UsesTheRangeAllSeedsCover) {
  const Polyline a{{0, 100}, {0, 1}};
  const Polyline b{{20, 60}, {5, 5}};
  const MeanCurve m = average_of_polylines({a, b}, 3);
  EXPECT_DOUBLE_EQ(m.x.front(), 20);
  EXPECT_DOUBLE_EQ(m.x.back(), 60);
  EXPECT_NEAR(m.mean[1], (0.4 + 5) / 2, 1e-12);
  const MeanCurve one = average_of_polylines({a}, 5);
  EXPECT_DOUBLE_EQ(one.stderr_of_mean[2], 0.0);
  EXPECT_THROW(average_of_polylines({}, 5), std::invalid_argument);
  EXPECT_THROW(average_of_polylines({Polyline{{0, 1}, {0, 0}}, Polyline{{2, 3}, {0, 0}}}, 5),
               std::invalid_argument);
}

TEST(Plot, ReadsCsvAndWritesPng) {
  const fs::path dir = fs::temp_directory_path() / "vlmhrl_agent_plot_test";
  fs::create_directories(dir);
  {
    std::ofstream f(dir / "a.csv");
    f << "frames,return_mean,return_std,success_rate,policy_loss,value_loss,entropy,fps\n"
      << "0,0.1,0,0,0,0,0,0\n1000,0.5,0,0,0,0,0,0\n1000,0.9,0,0,0,0,0,0\n2000,0.8,0,0,0,0,0,0\n";
  }
  const Polyline p = read_csv_polyline(dir / "a.csv", "frames", "return_mean");
  EXPECT_EQ(p.x, (std::vector<double>{0, 1000, 2000}));  // the repeated frame is dropped
  EXPECT_EQ(p.y, (std::vector<double>{0.1, 0.5, 0.8}));
  EXPECT_DOUBLE_EQ(interpolate(p, 500), 0.3);
  EXPECT_THROW(read_csv_polyline(dir / "a.csv", "frames", "nope"), std::runtime_error);
  const fs::path png = dir / "curve.png";
  fs::remove(png);
  plot_curves_png(png,
                  {{"VLM-HRL", average_of_polylines({p}, 50)},
                   {"baseline", average_of_polylines({Polyline{{0, 2000}, {0, 0.2}}}, 50)}},
                  "test", "frames", "return_mean");
  ASSERT_TRUE(fs::exists(png));
  std::ifstream f(png, std::ios::binary);
  char sig[8];
  f.read(sig, 8);
  EXPECT_EQ(std::string(sig + 1, 3), "PNG");
  EXPECT_GT(fs::file_size(png), 2000u);
}

}  // namespace
}  // namespace vlmhrl::agent
