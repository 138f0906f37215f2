// Linear layers: forward and backward side by side (docs/design/backward.md §5.1).
#include "vlmhrl/model/ops/linear.h"

#include <string>

#include "vlmhrl/model/gemm.h"
#include "vlmhrl/model/threads.h"

namespace vlmhrl::model {

namespace {

struct LinearDims {
  int64_t rows, in, out;
};

LinearDims check_linear(const char* op, TensorView y, TensorView x, TensorView weight,
                        TensorView bias, WeightLayout layout) {
  check_present(op, "inp", x);
  check_present(op, "out/dout", y);
  check_shape(op, "weight", weight, {-1, -1});
  const int64_t in = layout == WeightLayout::kOutIn ? weight.shape[1] : weight.shape[0];
  const int64_t out = layout == WeightLayout::kOutIn ? weight.shape[0] : weight.shape[1];
  auto shapes = [&] {
    return " (inp " + x.str() + ", weight " + weight.str() + ", out " + y.str() +
           (layout == WeightLayout::kOutIn ? ", [out,in] layout)" : ", [in,out] layout)");
  };
  if (!(x.cols() == in)) fail_arg(op, "inp's last dimension does not match the weight" + shapes());
  if (!(y.cols() == out && y.rows() == x.rows()))
    fail_arg(op, "out does not have inp's rows and the weight's outputs" + shapes());
  if (!bias.empty()) check_numel(op, "bias", bias, out);
  return {x.rows(), in, out};
}

}  // namespace

// out [R,OC] = inp [R,IC] W^T + b   (W [OC,IC])
// out [R,OC] = inp [R,IC] W + b     (W [IC,OC])
void linear_forward(TensorView out, TensorView inp, TensorView weight, TensorView bias,
                    WeightLayout layout) {
  const auto d = check_linear("linear_forward", out, inp, weight, bias, layout);
  float beta = 0.0f;
  if (!bias.empty()) {
    for (int64_t r = 0; r < d.rows; ++r) {
      float* o = out.data + r * d.out;
      for (int64_t c = 0; c < d.out; ++c) o[c] = bias.data[c];
    }
    beta = 1.0f;
  }
  if (layout == WeightLayout::kOutIn) {
    gemm(false, true, d.rows, d.out, d.in, 1.0f, inp.data, d.in, weight.data, d.in, beta, out.data,
         d.out);
  } else {
    gemm(false, false, d.rows, d.out, d.in, 1.0f, inp.data, d.in, weight.data, d.out, beta,
         out.data, d.out);
  }
}

// dinp [R,IC] += dout [R,OC] W (or W^T);  dW += dout^T inp (or inp^T dout);  db += sum_r dout
void linear_backward(TensorView dinp, TensorView dweight, TensorView dbias, TensorView dout,
                     TensorView inp, TensorView weight, WeightLayout layout) {
  const auto d = check_linear("linear_backward", dout, inp, weight, dbias, layout);
  if (!dinp.empty()) {
    check_same_shape("linear_backward", "dinp", dinp, "inp", inp);
    if (layout == WeightLayout::kOutIn) {
      gemm(false, false, d.rows, d.in, d.out, 1.0f, dout.data, d.out, weight.data, d.in, 1.0f,
           dinp.data, d.in);
    } else {
      gemm(false, true, d.rows, d.in, d.out, 1.0f, dout.data, d.out, weight.data, d.out, 1.0f,
           dinp.data, d.in);
    }
  }
  if (!dweight.empty()) {
    check_same_shape("linear_backward", "dweight", dweight, "weight", weight);
    if (layout == WeightLayout::kOutIn) {
      gemm(true, false, d.out, d.in, d.rows, 1.0f, dout.data, d.out, inp.data, d.in, 1.0f,
           dweight.data, d.in);
    } else {
      gemm(true, false, d.in, d.out, d.rows, 1.0f, inp.data, d.in, dout.data, d.out, 1.0f,
           dweight.data, d.out);
    }
  }
  if (!dbias.empty()) {
    parallel_for(d.out, 64, [&](int64_t c0, int64_t c1) {
      for (int64_t r = 0; r < d.rows; ++r) {
        const float* g = dout.data + r * d.out;
        for (int64_t c = c0; c < c1; ++c) dbias.data[c] += g[c];
      }
    });
  }
}

// Beta 0 instead of beta 1 over zeros: the same value in every element (a zero may differ in
// sign), without reading C.
void linear_backward_input_set(TensorView dinp, TensorView dout, TensorView weight,
                               WeightLayout layout) {
  const auto d = check_linear("linear_backward_input_set", dout, dinp, weight, {}, layout);
  if (layout == WeightLayout::kOutIn) {
    gemm(false, false, d.rows, d.in, d.out, 1.0f, dout.data, d.out, weight.data, d.in, 0.0f,
         dinp.data, d.in);
  } else {
    gemm(false, true, d.rows, d.in, d.out, 1.0f, dout.data, d.out, weight.data, d.out, 0.0f,
         dinp.data, d.in);
  }
}

}  // namespace vlmhrl::model
