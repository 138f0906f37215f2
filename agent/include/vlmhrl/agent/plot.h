// Learning curves: reading the trainers' CSV logs, merging seeds by Average-of-Polylines
// (paper Appendix E: every seed's curve is linearly interpolated on a common frame grid, then
// the mean and the standard error are taken per grid point) and drawing them to a PNG.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

namespace vlmhrl::agent {

struct Polyline {
  std::vector<double> x, y;  // x strictly increasing
};

// Reads columns x_column and y_column of a CSV with a header row. Rows with a repeated or
// decreasing x are dropped (a resumed run may repeat a row). Throws naming the file/column.
Polyline read_csv_polyline(const std::filesystem::path& path, const std::string& x_column,
                           const std::string& y_column);

// Linear interpolation of p at x (clamped to the end values outside p's range).
double interpolate(const Polyline& p, double x);

struct MeanCurve {
  std::vector<double> x, mean, stderr_of_mean;
  int seeds = 0;
  // When the seeds' curves end at different frames, the mean stops with the shortest: the
  // longest seed's last frame (else 0), which the plot's legend names.
  double longest_seed_end = 0.0;
};

// The longest curve's last x when it runs past `end` (where a mean over all of them stops),
// else 0: MeanCurve::longest_seed_end.
double longest_end_past(const std::vector<Polyline>& curves, double end);

// Average-of-Polylines over seeds: a grid of `points` evenly spaced frames over the range all
// curves cover ([max of the first x, min of the last x]); at each grid frame the mean of the
// interpolated values and the standard error (sample standard deviation / sqrt(n); 0 for one
// seed). Throws when there are no curves or their ranges do not overlap.
MeanCurve average_of_polylines(const std::vector<Polyline>& curves, int points = 200);

struct PlotSeries {
  std::string label;
  MeanCurve curve;
};

// Draws the series (mean line ending in a dot, and a shaded +-1 standard error band) with
// axes, ticks, labels, a legend below the plot (it never covers a curve; each series with its
// seed count, and where it stops when its seeds differ in length) and a line naming the band,
// and writes a PNG (OpenCV). Throws when the file cannot be written.
void plot_curves_png(const std::filesystem::path& out, const std::vector<PlotSeries>& series,
                     const std::string& title, const std::string& x_label,
                     const std::string& y_label, int width = 900, int height = 600);

}  // namespace vlmhrl::agent
