// Embedding lookup and its scatter-add backward (models.md 5.15).
#include "vlmhrl/model/ops/embedding.h"

#include <string>

namespace vlmhrl::model {

namespace {
void check_embedding(const char* op, TensorView rows, std::span<const int32_t> ids,
                     TensorView table) {
  check_shape(op, "table", table, {-1, -1});
  check_present(op, "out/dout", rows);
  check_arg(rows.cols() == table.shape[1] && rows.rows() == static_cast<int64_t>(ids.size()), op,
            "out " + rows.str() + " must be [" + std::to_string(ids.size()) + "," +
                std::to_string(table.shape[1]) + "] for " + std::to_string(ids.size()) +
                " ids and table " + table.str());
  for (size_t i = 0; i < ids.size(); ++i) {
    check_arg(ids[i] >= 0 && ids[i] < table.shape[0], op,
              "id " + std::to_string(ids[i]) + " at position " + std::to_string(i) +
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

}  // namespace vlmhrl::model
