// BatchNorm2d, train and eval (docs/design/skill-network.md §1.6, docs/design/backward.md §5.10). x
// is [N,C,H,W] (or [N,C,S]). See ops.h for the conventions.
#pragma once

#include "vlmhrl/model/tensor.h"

namespace vlmhrl::model {

// Train mode: batch statistics over N*H*W per channel (biased variance for normalising).
// mean, rstd [C]: caches. running_mean/var [C] (may both be empty) are updated:
//   rm = (1-momentum) rm + momentum mean;  rv = (1-momentum) rv + momentum var * m/(m-1).
void batchnorm2d_forward_train(TensorView out, TensorView mean, TensorView rstd,
                               TensorView running_mean, TensorView running_var, TensorView inp,
                               TensorView weight, TensorView bias, float momentum = 0.1f,
                               float eps = 1e-5f);
// dinp += (weight rstd / m) (m dout - sum dout - xhat sum(dout xhat));
// dweight += sum(dout xhat); dbias += sum(dout).
void batchnorm2d_backward_train(TensorView dinp, TensorView dweight, TensorView dbias,
                                TensorView dout, TensorView inp, TensorView weight, TensorView mean,
                                TensorView rstd);

// Eval mode: out = weight (inp - rm) / sqrt(rv + eps) + bias.
void batchnorm2d_forward_eval(TensorView out, TensorView inp, TensorView weight, TensorView bias,
                              TensorView running_mean, TensorView running_var, float eps = 1e-5f);
void batchnorm2d_backward_eval(TensorView dinp, TensorView dweight, TensorView dbias,
                               TensorView dout, TensorView inp, TensorView weight,
                               TensorView running_mean, TensorView running_var, float eps = 1e-5f);

}  // namespace vlmhrl::model
