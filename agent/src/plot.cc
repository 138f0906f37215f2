#include "vlmhrl/agent/plot.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <limits>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>
#include <stdexcept>

namespace vlmhrl::agent {

namespace {

std::vector<std::string> split_csv(const std::string& line) {
  std::vector<std::string> out;
  std::string cur;
  for (char c : line) {
    if (c == ',') {
      out.push_back(cur);
      cur.clear();
    } else if (c != '\r') {
      cur += c;
    }
  }
  out.push_back(cur);
  return out;
}

}  // namespace

Polyline read_csv_polyline(const std::filesystem::path& path, const std::string& x_column,
                           const std::string& y_column) {
  std::ifstream f(path);
  if (!f) throw std::runtime_error("plot: cannot read " + path.string());
  std::string line;
  if (!std::getline(f, line)) throw std::runtime_error("plot: " + path.string() + " is empty");
  const auto header = split_csv(line);
  const auto col = [&](const std::string& name) {
    const auto it = std::find(header.begin(), header.end(), name);
    if (it == header.end())
      throw std::runtime_error("plot: " + path.string() + " has no column \"" + name + "\"");
    return static_cast<size_t>(it - header.begin());
  };
  const size_t xi = col(x_column), yi = col(y_column);
  Polyline p;
  int row = 1;
  while (std::getline(f, line)) {
    ++row;
    if (line.empty()) continue;
    const auto cells = split_csv(line);
    if (cells.size() <= std::max(xi, yi))
      throw std::runtime_error("plot: " + path.string() + " row " + std::to_string(row) + " has " +
                               std::to_string(cells.size()) + " cells");
    const double x = std::stod(cells[xi]), y = std::stod(cells[yi]);
    if (!p.x.empty() && x <= p.x.back()) continue;
    p.x.push_back(x);
    p.y.push_back(y);
  }
  if (p.x.empty()) throw std::runtime_error("plot: " + path.string() + " has no data rows");
  return p;
}

double interpolate(const Polyline& p, double x) {
  if (p.x.empty()) throw std::invalid_argument("interpolate: empty polyline");
  if (x <= p.x.front()) return p.y.front();
  if (x >= p.x.back()) return p.y.back();
  const size_t hi = static_cast<size_t>(std::upper_bound(p.x.begin(), p.x.end(), x) - p.x.begin());
  const size_t lo = hi - 1;
  const double t = (x - p.x[lo]) / (p.x[hi] - p.x[lo]);
  return p.y[lo] + t * (p.y[hi] - p.y[lo]);
}

MeanCurve average_of_polylines(const std::vector<Polyline>& curves, int points) {
  if (curves.empty()) throw std::invalid_argument("average_of_polylines: no curves");
  if (points < 2) throw std::invalid_argument("average_of_polylines: points must be >= 2");
  double lo = -std::numeric_limits<double>::infinity();
  double hi = std::numeric_limits<double>::infinity();
  for (const Polyline& c : curves) {
    if (c.x.empty()) throw std::invalid_argument("average_of_polylines: an empty curve");
    lo = std::max(lo, c.x.front());
    hi = std::min(hi, c.x.back());
  }
  if (hi < lo) throw std::invalid_argument("average_of_polylines: the curves do not overlap");
  MeanCurve m;
  m.seeds = static_cast<int>(curves.size());
  m.longest_seed_end = longest_end_past(curves, hi);
  const int n = hi > lo ? points : 1;
  for (int i = 0; i < n; ++i) {
    const double x = n == 1 ? lo : lo + (hi - lo) * i / (n - 1);
    double sum = 0.0;
    std::vector<double> v;
    for (const Polyline& c : curves) v.push_back(interpolate(c, x));
    for (double y : v) sum += y;
    const double mean = sum / static_cast<double>(v.size());
    double se = 0.0;
    if (v.size() > 1) {
      double ss = 0.0;
      for (double y : v) ss += (y - mean) * (y - mean);
      se = std::sqrt(ss / static_cast<double>(v.size() - 1)) /
           std::sqrt(static_cast<double>(v.size()));
    }
    m.x.push_back(x);
    m.mean.push_back(mean);
    m.stderr_of_mean.push_back(se);
  }
  return m;
}

double longest_end_past(const std::vector<Polyline>& curves, double end) {
  double longest = 0.0;
  for (const Polyline& c : curves)
    if (!c.x.empty()) longest = std::max(longest, c.x.back());
  return longest > end + 1e-9 * std::max(1.0, std::abs(end)) ? longest : 0.0;
}

namespace {

// "Nice" tick step for a range (1, 2 or 5 times a power of ten).
double tick_step(double range, int target) {
  if (range <= 0) return 1.0;
  const double raw = range / target;
  const double p = std::pow(10.0, std::floor(std::log10(raw)));
  for (double m : {1.0, 2.0, 5.0, 10.0})
    if (raw <= m * p) return m * p;
  return 10.0 * p;
}

std::string tick_label(double v) {
  char buf[32];
  const double a = std::fabs(v);
  if (a >= 1e6)
    std::snprintf(buf, sizeof(buf), "%gM", v / 1e6);
  else if (a >= 1e3)
    std::snprintf(buf, sizeof(buf), "%gk", v / 1e3);
  else
    std::snprintf(buf, sizeof(buf), "%g", v);
  return buf;
}

// 25113 -> "25.1k", 1000320 -> "1M": three significant digits, for the legend.
std::string short_count(double v) {
  char buf[32];
  if (std::abs(v) >= 1e6) {
    std::snprintf(buf, sizeof buf, "%.3gM", v / 1e6);
  } else if (std::abs(v) >= 1e3) {
    std::snprintf(buf, sizeof buf, "%.3gk", v / 1e3);
  } else {
    std::snprintf(buf, sizeof buf, "%.3g", v);
  }
  return buf;
}

}  // namespace

void plot_curves_png(const std::filesystem::path& out, const std::vector<PlotSeries>& series,
                     const std::string& title, const std::string& x_label,
                     const std::string& y_label, int width, int height) {
  if (series.empty()) throw std::invalid_argument("plot: nothing to draw");
  double x0 = std::numeric_limits<double>::infinity(), x1 = -x0, y0 = x0, y1 = -x0;
  for (const PlotSeries& s : series)
    for (size_t i = 0; i < s.curve.x.size(); ++i) {
      x0 = std::min(x0, s.curve.x[i]);
      x1 = std::max(x1, s.curve.x[i]);
      y0 = std::min(y0, s.curve.mean[i] - s.curve.stderr_of_mean[i]);
      y1 = std::max(y1, s.curve.mean[i] + s.curve.stderr_of_mean[i]);
    }
  if (x1 <= x0) x1 = x0 + 1.0;
  y0 = std::min(y0, 0.0);
  if (y1 <= y0) y1 = y0 + 1.0;
  const double ystep = tick_step(y1 - y0, 6), xstep = tick_step(x1 - x0, 6);
  y0 = std::floor(y0 / ystep) * ystep;
  y1 = std::ceil(y1 / ystep) * ystep;

  // Below the plot: the x label, the legend (one row per series) and the band's meaning.
  const int legend_rows = static_cast<int>(series.size());
  height += 22 * legend_rows + 24;
  cv::Mat img(height, width, CV_8UC3, cv::Scalar(255, 255, 255));
  const int left = 90, right = 30, top = 50, bottom = 70 + 22 * legend_rows + 24;
  const int pw = width - left - right, ph = height - top - bottom;
  const auto px = [&](double x) { return left + static_cast<int>((x - x0) / (x1 - x0) * pw); };
  const auto py = [&](double y) { return top + ph - static_cast<int>((y - y0) / (y1 - y0) * ph); };
  const cv::Scalar black(0, 0, 0), grid(225, 225, 225);
  const int font = cv::FONT_HERSHEY_SIMPLEX;
  for (double y = y0; y <= y1 + 1e-9 * ystep; y += ystep) {
    cv::line(img, {left, py(y)}, {left + pw, py(y)}, grid, 1);
    cv::line(img, {left - 5, py(y)}, {left, py(y)}, black, 1);
    const std::string t = tick_label(std::round(y / ystep) * ystep);
    int base = 0;
    const cv::Size sz = cv::getTextSize(t, font, 0.45, 1, &base);
    cv::putText(img, t, {left - 8 - sz.width, py(y) + sz.height / 2}, font, 0.45, black, 1,
                cv::LINE_AA);
  }
  for (double x = std::ceil(x0 / xstep) * xstep; x <= x1 + 1e-9 * xstep; x += xstep) {
    cv::line(img, {px(x), top}, {px(x), top + ph}, grid, 1);
    cv::line(img, {px(x), top + ph}, {px(x), top + ph + 5}, black, 1);
    const std::string t = tick_label(x);
    int base = 0;
    const cv::Size sz = cv::getTextSize(t, font, 0.45, 1, &base);
    cv::putText(img, t, {px(x) - sz.width / 2, top + ph + 22}, font, 0.45, black, 1, cv::LINE_AA);
  }
  cv::rectangle(img, {left, top}, {left + pw, top + ph}, black, 1);
  {
    int base = 0;
    const cv::Size sz = cv::getTextSize(title, font, 0.6, 1, &base);
    cv::putText(img, title, {(width - sz.width) / 2, 30}, font, 0.6, black, 1, cv::LINE_AA);
    const cv::Size xs = cv::getTextSize(x_label, font, 0.5, 1, &base);
    cv::putText(img, x_label, {left + (pw - xs.width) / 2, top + ph + 48}, font, 0.5, black, 1,
                cv::LINE_AA);
    // The y label is drawn horizontally, then rotated into the left margin.
    const cv::Size ys = cv::getTextSize(y_label, font, 0.5, 1, &base);
    cv::Mat lab(ys.height + base + 4, ys.width + 4, CV_8UC3, cv::Scalar(255, 255, 255));
    cv::putText(lab, y_label, {2, ys.height + 2}, font, 0.5, black, 1, cv::LINE_AA);
    cv::Mat rot;
    cv::rotate(lab, rot, cv::ROTATE_90_COUNTERCLOCKWISE);
    const int ry = std::max(0, top + (ph - rot.rows) / 2);
    if (rot.rows + ry <= height && rot.cols + 8 <= left)
      rot.copyTo(img(cv::Rect(8, ry, rot.cols, rot.rows)));
  }
  const cv::Scalar palette[] = {{180, 119, 31}, {14, 127, 255},  {44, 160, 44},
                                {40, 39, 214},  {189, 103, 148}, {75, 86, 140}};
  for (size_t s = 0; s < series.size(); ++s) {
    const MeanCurve& c = series[s].curve;
    const cv::Scalar col = palette[s % 6];
    if (c.x.size() > 1) {
      std::vector<cv::Point> band;
      for (size_t i = 0; i < c.x.size(); ++i)
        band.emplace_back(px(c.x[i]), py(c.mean[i] + c.stderr_of_mean[i]));
      for (size_t i = c.x.size(); i-- > 0;)
        band.emplace_back(px(c.x[i]), py(c.mean[i] - c.stderr_of_mean[i]));
      cv::Mat overlay = img.clone();
      cv::fillPoly(overlay, std::vector<std::vector<cv::Point>>{band}, col);
      cv::addWeighted(overlay, 0.2, img, 0.8, 0.0, img);
    }
    std::vector<cv::Point> line;
    for (size_t i = 0; i < c.x.size(); ++i) line.emplace_back(px(c.x[i]), py(c.mean[i]));
    cv::polylines(img, line, false, col, 2, cv::LINE_AA);
    if (!line.empty()) cv::circle(img, line.back(), 4, col, cv::FILLED, cv::LINE_AA);
  }
  // The legend, under the x label: outside the plot, so it covers no curve.
  int ly = top + ph + 48 + 26;
  for (size_t s = 0; s < series.size(); ++s, ly += 22) {
    const MeanCurve& c = series[s].curve;
    std::string label =
        series[s].label + " (" + std::to_string(c.seeds) + (c.seeds == 1 ? " seed" : " seeds");
    if (c.longest_seed_end > 0 && !c.x.empty()) {
      label += "; stops at " + short_count(c.x.back()) + " with its shortest seed, the longest " +
               "runs to " + short_count(c.longest_seed_end);
    }
    label += ")";
    cv::line(img, {left + 10, ly - 4}, {left + 40, ly - 4}, palette[s % 6], 3);
    cv::putText(img, label, {left + 47, ly}, font, 0.5, black, 1, cv::LINE_AA);
  }
  cv::putText(img,
              "line: mean over seeds (Average-of-Polylines); shaded band: +-1 standard error of "
              "that mean (none for one seed)",
              {left + 10, ly}, font, 0.42, cv::Scalar(90, 90, 90), 1, cv::LINE_AA);
  if (!cv::imwrite(out.string(), img))
    throw std::runtime_error("plot: cannot write " + out.string());
}

}  // namespace vlmhrl::agent
