// Embedding lookup and its scatter-add backward (docs/design/backward.md §5.15).
#include "vlmhrl/model/ops/embedding.h"

#include <string>

namespace vlmhrl::model {

namespace {
void check_embedding(const char* op, TensorView rows, std::span<const int32_t> ids,
                     TensorView table) {
  check_shape(op, "table", table, {-1, -1});
  check_present(op, "out/dout", rows);
  if (!(rows.cols() == table.shape[1] && rows.rows() == static_cast<int64_t>(ids.size())))
    fail_arg(op, "out " + rows.str() + " must be [" + std::to_string(ids.size()) + "," +
                     std::to_string(table.shape[1]) + "] for " + std::to_string(ids.size()) +
                     " ids and table " + table.str());
  for (size_t i = 0; i < ids.size(); ++i) {
    if (!(ids[i] >= 0 && ids[i] < table.shape[0]))
      fail_arg(op, "id " + std::to_string(ids[i]) + " at position " + std::to_string(i) +
                       " is outside the table's " + std::to_string(table.shape[0]) + " rows");
  }
}
}  // namespace

// out[n, :] (+)= table[ids[n], :]
void embedding_forward(TensorView out, std::span<const int32_t> ids, TensorView table,
                       bool accumulate) {
  check_embedding("embedding_forward", out, ids, table);
  const int64_t C = table.shape[1];
  for (size_t n = 0; n < ids.size(); ++n) {
    const float* src = table.data + ids[n] * C;
    float* dst = out.data + static_cast<int64_t>(n) * C;
    if (accumulate) {
      for (int64_t c = 0; c < C; ++c) dst[c] += src[c];
    } else {
      for (int64_t c = 0; c < C; ++c) dst[c] = src[c];
    }
  }
}

// dtable[ids[n], :] += dout[n, :]
void embedding_backward(TensorView dtable, TensorView dout, std::span<const int32_t> ids) {
  if (dtable.empty()) return;
  check_embedding("embedding_backward", dout, ids, dtable);
  const int64_t C = dtable.shape[1];
  for (size_t n = 0; n < ids.size(); ++n) {
    float* dst = dtable.data + ids[n] * C;
    const float* g = dout.data + static_cast<int64_t>(n) * C;
    for (int64_t c = 0; c < C; ++c) dst[c] += g[c];
  }
}

namespace {
// Returns K (bytes per cell) after checking out/dout [R, C] against image and table.
int64_t check_bow(const char* op, TensorView y, std::span<const uint8_t> image, TensorView table,
                  int64_t max_value) {
  check_shape(op, "table", table, {-1, -1});
  check_present(op, "out/dout", y);
  if (!(y.cols() == table.shape[1]))
    fail_arg(op, "out " + y.str() + " must have the table's " + std::to_string(table.shape[1]) +
                     " channels last");
  const int64_t cells = y.rows();
  if (!(cells > 0 && static_cast<int64_t>(image.size()) % cells == 0))
    fail_arg(op, "image holds " + std::to_string(image.size()) + " bytes, not a multiple of the " +
                     std::to_string(cells) + " cells of out " + y.str());
  const int64_t K = static_cast<int64_t>(image.size()) / cells;
  for (size_t i = 0; i < image.size(); ++i) {
    const int64_t idx = image[i] + static_cast<int64_t>(i % static_cast<size_t>(K)) * max_value;
    if (!(image[i] < max_value && idx < table.shape[0]))
      fail_arg(op, "image value " + std::to_string(image[i]) + " at byte " + std::to_string(i) +
                       " gives row " + std::to_string(idx) + " outside the table " + table.str());
  }
  return K;
}
}  // namespace

void bow_embedding_forward(TensorView out, std::span<const uint8_t> image, TensorView table,
                           int64_t max_value) {
  const int64_t K = check_bow("bow_embedding_forward", out, image, table, max_value);
  const int64_t R = out.rows(), C = out.cols();
  for (int64_t r = 0; r < R; ++r) {
    const uint8_t* cell = image.data() + r * K;
    float* o = out.data + r * C;
    const float* first = table.data + static_cast<int64_t>(cell[0]) * C;
    for (int64_t c = 0; c < C; ++c) o[c] = first[c];
    for (int64_t k = 1; k < K; ++k) {
      const float* row = table.data + (cell[k] + k * max_value) * C;
      for (int64_t c = 0; c < C; ++c) o[c] += row[c];
    }
  }
}

void bow_embedding_backward(TensorView dtable, TensorView dout, std::span<const uint8_t> image,
                            int64_t max_value) {
  if (dtable.empty()) return;
  const int64_t K = check_bow("bow_embedding_backward", dout, image, dtable, max_value);
  const int64_t R = dout.rows(), C = dout.cols();
  for (int64_t r = 0; r < R; ++r) {
    const uint8_t* cell = image.data() + r * K;
    const float* g = dout.data + r * C;
    for (int64_t k = 0; k < K; ++k) {
      float* row = dtable.data + (cell[k] + k * max_value) * C;
      for (int64_t c = 0; c < C; ++c) row[c] += g[c];
    }
  }
}

}  // namespace vlmhrl::model
