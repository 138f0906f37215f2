#include "vlmhrl/model/rng.h"

#include <cmath>
#include <stdexcept>

namespace vlmhrl::model {

Rng::Rng(uint64_t s) {
  seed(s);
}

void Rng::seed(uint64_t s) {
  gen_.reseed(s);
  has_spare_ = false;
}

uint64_t Rng::next_u64() {
  return gen_.next();
}

float Rng::uniform() {
  return static_cast<float>(next_u64() >> 40) * 0x1.0p-24f;
}
double Rng::uniform_double() {
  return static_cast<double>(next_u64() >> 11) * 0x1.0p-53;
}
float Rng::uniform(float lo, float hi) {
  return lo + (hi - lo) * uniform();
}

uint64_t Rng::below(uint64_t n) {
  if (n == 0) throw std::invalid_argument("Rng::below: n is 0");
  const uint64_t limit = (~uint64_t{0}) - (~uint64_t{0}) % n;
  uint64_t x;
  do x = next_u64();
  while (x >= limit);
  return x % n;
}

float Rng::normal() {
  if (has_spare_) {
    has_spare_ = false;
    return static_cast<float>(spare_);
  }
  double u1;
  do u1 = uniform_double();
  while (u1 <= 0.0);
  const double u2 = uniform_double();
  const double r = std::sqrt(-2.0 * std::log(u1));
  const double a = 6.283185307179586 * u2;
  spare_ = r * std::sin(a);
  has_spare_ = true;
  return static_cast<float>(r * std::cos(a));
}

void init_constant(TensorView t, float value) {
  for (int64_t i = 0, n = t.numel(); i < n; ++i) t.data[i] = value;
}

void init_uniform(TensorView t, Rng& rng, float lo, float hi) {
  for (int64_t i = 0, n = t.numel(); i < n; ++i) t.data[i] = rng.uniform(lo, hi);
}

void init_normal(TensorView t, Rng& rng, float mean, float std) {
  for (int64_t i = 0, n = t.numel(); i < n; ++i) t.data[i] = rng.normal(mean, std);
}

void init_fan_in_uniform(TensorView t, Rng& rng, int64_t fan_in) {
  if (fan_in <= 0) throw std::invalid_argument("init_fan_in_uniform: fan_in must be positive");
  const float bound = static_cast<float>(1.0 / std::sqrt(static_cast<double>(fan_in)));
  init_uniform(t, rng, -bound, bound);
}

void init_row_normalized(TensorView t, Rng& rng) {
  check_shape("init_row_normalized", "weight", t, {-1, -1});
  init_normal(t, rng, 0.0f, 1.0f);
  const int64_t rows = t.shape[0], cols = t.shape[1];
  for (int64_t r = 0; r < rows; ++r) {
    float* w = t.data + r * cols;
    double ss = 0;
    for (int64_t c = 0; c < cols; ++c) ss += static_cast<double>(w[c]) * w[c];
    const float inv = ss > 0 ? static_cast<float>(1.0 / std::sqrt(ss)) : 0.0f;
    for (int64_t c = 0; c < cols; ++c) w[c] *= inv;
  }
}

}  // namespace vlmhrl::model
