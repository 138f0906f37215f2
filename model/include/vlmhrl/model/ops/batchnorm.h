// BatchNorm2d on channel-last images, train and eval (docs/design/skill-network.md §1.6,
// docs/design/backward.md §5.10). inp is [..., C]: every leading position (image, row, column)
// is one of the m values each channel is normalised over. See ops.h for the conventions.
#pragma once

#include <functional>
#include <span>

#include "vlmhrl/model/tensor.h"

namespace vlmhrl::model {

// Adds a buffer over the processes of a data-parallel run, in place, the same on every process
// (base::Communicator::sum). Given to the train-mode ops, it makes the batch every process's
// rows together (synchronised BatchNorm); every process must then call the op.
using CrossProcessSum = std::function<void(std::span<double>)>;

// Train mode: batch statistics over the m = numel / C rows per channel (biased variance for
// normalising, sums in double). mean, rstd [C]: caches. running_mean/var [C] (may both be
// empty) are updated in float, as PyTorch does:
//   rm = (1-momentum) rm + momentum mean;  rv = (1-momentum) rv + momentum var * m/(m-1).
// With `across` the statistics (and m) run over every process's rows.
void batchnorm_forward_train(TensorView out, TensorView mean, TensorView rstd,
                             TensorView running_mean, TensorView running_var, TensorView inp,
                             TensorView weight, TensorView bias, float momentum = 0.1f,
                             float eps = 1e-5f, const CrossProcessSum* across = nullptr);
// The batch statistics of a batch split over processes (data-parallel training), in the
// steps batchnorm_forward_train takes, with each step's sums added over the processes before
// the next (m: the rows of all processes):
//   batchnorm_channel_sums:   sum[c] += sum_r inp[r,c]               then mean = sum / m;
//   batchnorm_channel_sq_dev: sq[c] += sum_r (inp[r,c] - mean[c])^2;
//   batchnorm_update_running: batchnorm_forward_train's running-statistics update for the
//                             whole batch (var = sq / m).
// batchnorm_forward_train runs the same three steps on one process.
void batchnorm_channel_sums(std::span<double> sum, TensorView inp);
void batchnorm_channel_sq_dev(std::span<double> sq, TensorView inp, std::span<const double> mean);
void batchnorm_update_running(TensorView running_mean, TensorView running_var,
                              std::span<const double> mean, std::span<const double> sq, int64_t m,
                              float momentum);

// dinp += weight rstd (dout - mean(dout) - xhat mean(dout xhat));
// dweight += sum(dout xhat); dbias += sum(dout). With `across` the means run over every
// process's rows; dweight and dbias get this process's sums.
void batchnorm_backward_train(TensorView dinp, TensorView dweight, TensorView dbias,
                              TensorView dout, TensorView inp, TensorView weight, TensorView mean,
                              TensorView rstd, const CrossProcessSum* across = nullptr);

// Eval mode: out = weight (inp - rm) / sqrt(rv + eps) + bias.
void batchnorm_forward_eval(TensorView out, TensorView inp, TensorView weight, TensorView bias,
                            TensorView running_mean, TensorView running_var, float eps = 1e-5f);
// dinp += dout weight / sqrt(rv + eps); dweight += sum(dout xhat); dbias += sum(dout).
void batchnorm_backward_eval(TensorView dinp, TensorView dweight, TensorView dbias, TensorView dout,
                             TensorView inp, TensorView weight, TensorView running_mean,
                             TensorView running_var, float eps = 1e-5f);

}  // namespace vlmhrl::model
