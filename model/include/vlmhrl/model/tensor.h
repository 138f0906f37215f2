// A light, non-owning view over float32 data: contiguous, row-major, up to 4 dimensions.
// Every op checks the shapes of the views it receives and throws std::invalid_argument naming
// the op, the argument and both the actual and the expected shapes.
#pragma once

#include <array>
#include <cstdint>
#include <initializer_list>
#include <string>

namespace vlmhrl::model {

inline constexpr int kMaxDims = 4;

struct TensorView {
  float* data = nullptr;
  int ndim = 0;
  std::array<int64_t, kMaxDims> shape{};

  TensorView() = default;
  // Throws std::invalid_argument if dims has more than kMaxDims entries or a negative entry.
  TensorView(float* d, std::initializer_list<int64_t> dims);

  // An empty view (data == nullptr) means "absent": an op skips an absent optional input
  // (e.g. no bias) and a backward skips an absent gradient output (e.g. a frozen weight).
  bool empty() const { return data == nullptr; }
  int64_t numel() const;
  // dim(i) with i < 0 counts from the end: dim(-1) is the last dimension.
  int64_t dim(int i) const;
  // Leading dimensions flattened: a [B,T,C] view has rows() == B*T and cols() == C.
  int64_t cols() const { return ndim == 0 ? 1 : shape[ndim - 1]; }
  int64_t rows() const { return cols() == 0 ? 0 : numel() / cols(); }
  // Same data, new shape with the same number of elements (throws otherwise).
  TensorView reshape(std::initializer_list<int64_t> dims) const;
  // Rows [begin, end) of the flattened [rows(), cols()] matrix, as a 2-D view.
  TensorView row_range(int64_t begin, int64_t end) const;
  // "[2,3,4]"; "(absent)" for an empty view.
  std::string str() const;
  bool same_shape(const TensorView& o) const;
};

// Shape checks used at op boundaries. `op` and `name` appear in the exception message.
// expected entries < 0 are wildcards ("any size").
void check_shape(const char* op, const char* name, const TensorView& t,
                 std::initializer_list<int64_t> expected);
void check_present(const char* op, const char* name, const TensorView& t);
void check_same_shape(const char* op, const char* name_a, const TensorView& a, const char* name_b,
                      const TensorView& b);
void check_numel(const char* op, const char* name, const TensorView& t, int64_t expected);
// Throws std::invalid_argument("<op>: <message>") unless cond. The message is built before
// the call, so hot paths write `if (!cond) fail_arg(op, ...)` and allocate only on failure.
void check_arg(bool cond, const char* op, const std::string& message);
[[noreturn]] void fail_arg(const char* op, const std::string& message);

}  // namespace vlmhrl::model
