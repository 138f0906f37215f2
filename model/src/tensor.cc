#include "vlmhrl/model/tensor.h"

#include <stdexcept>

namespace vlmhrl::model {

TensorView::TensorView(float* d, std::initializer_list<int64_t> dims) : data(d) {
  if (dims.size() > kMaxDims) {
    throw std::invalid_argument("TensorView: " + std::to_string(dims.size()) +
                                " dimensions, at most 4 supported");
  }
  for (int64_t v : dims) {
    if (v < 0) throw std::invalid_argument("TensorView: negative dimension " + std::to_string(v));
    shape[ndim++] = v;
  }
}

int64_t TensorView::numel() const {
  int64_t n = 1;
  for (int i = 0; i < ndim; ++i) n *= shape[i];
  return n;
}

int64_t TensorView::dim(int i) const {
  const int k = i < 0 ? ndim + i : i;
  if (k < 0 || k >= ndim) {
    throw std::out_of_range("TensorView::dim(" + std::to_string(i) + ") of shape " + str());
  }
  return shape[k];
}

TensorView TensorView::reshape(std::initializer_list<int64_t> dims) const {
  TensorView v(data, dims);
  if (v.numel() != numel()) {
    throw std::invalid_argument("TensorView::reshape: " + str() + " to " + v.str() +
                                " changes the number of elements");
  }
  return v;
}

TensorView TensorView::row_range(int64_t begin, int64_t end) const {
  if (begin < 0 || end < begin || end > rows()) {
    throw std::out_of_range("TensorView::row_range [" + std::to_string(begin) + "," +
                            std::to_string(end) + ") of shape " + str());
  }
  return TensorView(data + begin * cols(), {end - begin, cols()});
}

std::string TensorView::str() const {
  if (data == nullptr) return "(absent)";
  std::string s = "[";
  for (int i = 0; i < ndim; ++i) {
    if (i) s += ",";
    s += std::to_string(shape[i]);
  }
  return s + "]";
}

bool TensorView::same_shape(const TensorView& o) const {
  if (ndim != o.ndim) return false;
  for (int i = 0; i < ndim; ++i) {
    if (shape[i] != o.shape[i]) return false;
  }
  return true;
}

void check_present(const char* op, const char* name, const TensorView& t) {
  if (t.empty()) throw std::invalid_argument(std::string(op) + ": " + name + " is absent");
}

void check_shape(const char* op, const char* name, const TensorView& t,
                 std::initializer_list<int64_t> expected) {
  check_present(op, name, t);
  bool ok = t.ndim == static_cast<int>(expected.size());
  int i = 0;
  for (int64_t e : expected) {
    if (ok && e >= 0 && t.shape[i] != e) ok = false;
    ++i;
  }
  if (!ok) {
    std::string want = "[";
    i = 0;
    for (int64_t e : expected) {
      if (i++) want += ",";
      want += e < 0 ? std::string("*") : std::to_string(e);
    }
    throw std::invalid_argument(std::string(op) + ": " + name + " has shape " + t.str() +
                                ", expected " + want + "]");
  }
}

void check_same_shape(const char* op, const char* name_a, const TensorView& a, const char* name_b,
                      const TensorView& b) {
  check_present(op, name_a, a);
  check_present(op, name_b, b);
  if (!a.same_shape(b)) {
    throw std::invalid_argument(std::string(op) + ": " + name_a + " has shape " + a.str() +
                                " but " + name_b + " has shape " + b.str());
  }
}

void check_numel(const char* op, const char* name, const TensorView& t, int64_t expected) {
  check_present(op, name, t);
  if (t.numel() != expected) {
    throw std::invalid_argument(std::string(op) + ": " + name + " has shape " + t.str() + " (" +
                                std::to_string(t.numel()) + " elements), expected " +
                                std::to_string(expected) + " elements");
  }
}

void fail_arg(const char* op, const std::string& message) {
  throw std::invalid_argument(std::string(op) + ": " + message);
}

void check_arg(bool cond, const char* op, const std::string& message) {
  if (!cond) throw std::invalid_argument(std::string(op) + ": " + message);
}

}  // namespace vlmhrl::model
