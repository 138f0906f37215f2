// The BabyAI 1.1 ACModel used by every skill (docs/design/skill-network.md): arch
// "bow_endpool_res", GRU instruction encoder (128), two FiLM blocks with residuals, global
// max-pool, LSTMCell memory (128), actor and critic heads. 1,270,536 trainable parameters.
//
// Every layer is an engine op (model/ops: bag-of-words embedding, conv 3x3, batchnorm, FiLM,
// global max-pool, GRU, LSTM cell, linear, activations); this class only wires them. Images
// are channel-last ([B, 49 cells, 128 channels], cell = view_x * 7 + view_y), as the ops take
// them. The parameters keep the PyTorch shapes of the reference (conv weights [O, C, 3, 3]);
// the Winograd transforms of each conv weight that the forward and the input gradient read
// are refreshed by params_changed().
//
// One forward call is one time step for B samples. Training unrolls R steps (BPTT) by keeping
// one StepCache per step and calling backward() from the last step to the first, passing the
// memory gradient from step t+1 into step t. Not thread-safe: one call at a time per model.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include "vlmhrl/model/ops/batchnorm.h"
#include "vlmhrl/model/ops/winograd.h"
#include "vlmhrl/model/params.h"

namespace vlmhrl::skills {

inline constexpr int kChannels = 128;     // image_dim = instr_dim = memory_dim
inline constexpr int kCells = 49;         // 7x7 view
inline constexpr int kObsBytes = 147;     // 7x7x3
inline constexpr int kBowMaxValue = 147;  // BOW offsets 0 / 147 / 294
inline constexpr int kWordRows = 100;     // word embedding rows
inline constexpr int kMemorySize = 256;   // [h | c]
inline constexpr int kHeadHidden = 64;
inline constexpr int kNumActions = 7;
inline constexpr int64_t kNumParameters = 1270536;

// Inputs of one step for B samples.
struct StepInput {
  int batch = 0;
  const uint8_t* obs = nullptr;        // [B,147], flat (vx*7 + vy)*3 + c
  const int32_t* instr = nullptr;      // [B,L] word ids, right-padded with 0
  const int32_t* instr_len = nullptr;  // [B], number of words, each in [1, L]
  int instr_max_len = 0;               // L
  const float* memory = nullptr;       // [B,256] or null (zeros)
  const float* mask = nullptr;         // [B] or null (ones); the model reads memory * mask

  static StepInput of(int batch, const uint8_t* obs, const int32_t* instr, const int32_t* instr_len,
                      int instr_max_len, const float* memory = nullptr,
                      const float* mask = nullptr) {
    return {batch, obs, instr, instr_len, instr_max_len, memory, mask};
  }
};

// Everything one forward step keeps for its backward; outputs included. Buffers only grow,
// so a cache reused at the same batch size allocates nothing.
struct StepCache {
  int B = 0, L = 0;
  bool train = true;
  std::vector<uint8_t> obs;               // [B*147] (the embedding's backward reads them)
  std::vector<int32_t> words;             // [B*L]
  std::vector<int32_t> lens;              // [B]
  std::vector<float> mask;                // [B]
  std::vector<float> x0, c1, a1, c2, a2;  // [B*49*128] BOW, conv1, relu(bn1), conv2, relu(bn2)
  struct Film {
    std::vector<float> f1, u, v, w, o, out;  // [B*49*128]
    std::vector<float> gamma, beta;          // [B*128]
  };
  std::array<Film, 2> film;
  std::array<std::vector<float>, 6> bn_mean, bn_rstd;  // [128] each (train mode)
  std::vector<int32_t> argmax;                         // [B*128] winning cell per channel
  std::vector<float> pooled;                           // [B*128] relu(maxpool)
  std::vector<float> wemb, gru_h, gru_gates;           // [B*L*128], [B*L*128], [B*L*512]
  std::vector<float> instr_emb;                        // [B*128]
  std::vector<float> h_in, c_in;                       // [B*128] memory * mask
  std::vector<float> lstm_gates, h_out, c_out;         // [B*512] i,f,g,o activated; [B*128]
  std::vector<float> actor_h, critic_h;                // [B*64] after tanh
  // Outputs.
  std::vector<float> logits;      // [B*7] raw actor output (log_softmax gives log pi)
  std::vector<float> value;       // [B]
  std::vector<float> memory_out;  // [B*256] = [h' | c']
};

class ACModel {
 public:
  // Creates and initialises the parameters (docs/design/skill-network.md §1.5) from seed.
  explicit ACModel(uint64_t seed = 1);
  ACModel(const ACModel&) = delete;
  ACModel& operator=(const ACModel&) = delete;

  model::ParamStore& params() { return params_; }
  // BatchNorm running statistics (not trained): "<bn>.running_mean", "<bn>.running_var".
  model::ParamStore& buffers() { return buffers_; }
  int64_t num_parameters() const { return params_.num_parameters(); }

  // Re-initialises every parameter and buffer from seed.
  void init(uint64_t seed);
  // Copies parameters and buffers from another model.
  void copy_from(ACModel& other);
  // Must be called after parameters change other than through the trainer's optimiser
  // (which calls it): initialisation, loading, finite-difference perturbation.
  void params_changed();
  // The Winograd tile of the convolutions on batches (default F(4x4), ops/winograd.h). F(2x2)
  // rounds about 10x less: finite-difference checks, whose quotients divide the loss's
  // rounding by the step, need it.
  void set_batch_conv_tile(model::WinogradTile tile);

  // One step. train = BatchNorm on batch statistics, updating the running statistics
  // (momentum 0.1); otherwise running statistics.
  void forward(const StepInput& in, StepCache& cache, bool train);
  // Backpropagates one step, adding (+=) into the parameter gradients. dlogits [B,7],
  // dvalue [B], dmem_out [B,256] (the gradient arriving at this step's memory output) may each
  // be null. dmem_in [B,256], if not null, receives (+=) the gradient of the step's memory
  // input, already multiplied by the mask.
  void backward(StepCache& cache, const float* dlogits, const float* dvalue, const float* dmem_out,
                float* dmem_in);
  // When false, the critic's gradient stops at the memory embedding: dvalue trains the critic
  // head only (used during imitation, where the value loss on 20x returns would otherwise
  // dominate the shared trunk's gradient). Default true (PPO: the full model).
  void set_critic_trunk_gradient(bool on) { critic_trunk_gradient_ = on; }
  // Train-mode BatchNorm over the rows of every process of a data-parallel run (null: this
  // process's rows alone); every process must then run the same forwards and backwards.
  void set_cross_process_sum(const model::CrossProcessSum* across) { across_ = across; }
  bool critic_trunk_gradient() const { return critic_trunk_gradient_; }

 private:
  struct ConvIds {
    model::ParamStore::Id w, b;
  };
  struct BnIds {
    model::ParamStore::Id w, b, rm, rv;
  };
  struct LinIds {
    model::ParamStore::Id w, b;
  };

  model::TensorView P(model::ParamStore::Id id) { return params_.value(id); }
  model::TensorView G(model::ParamStore::Id id) { return params_.grad(id); }
  model::TensorView Buf(model::ParamStore::Id id) { return buffers_.value(id); }

  void conv_forward(int k, const float* x, float* out, int B);
  void conv_backward(int k, const float* x, const float* dy, float* dx, int B);
  void bn_forward(int k, const float* x, float* out, int B, bool train, StepCache& c);
  void bn_backward(int k, const float* x, const float* dy, float* dx, int B, StepCache& c);
  // A linear layer l on rows [rows, in_dim] -> [rows, out_dim], and its backward (din may be
  // null).
  void linear(const LinIds& l, const float* in, float* out, int64_t rows, int64_t out_dim,
              int64_t in_dim);
  void linear_back(const LinIds& l, float* din, const float* dout, const float* in, int64_t rows,
                   int64_t out_dim, int64_t in_dim);

  model::ParamStore params_, buffers_;
  model::ParamStore::Id bow_, word_;
  model::ParamStore::Id gru_wih_, gru_whh_, gru_bih_, gru_bhh_;
  model::ParamStore::Id lstm_wih_, lstm_whh_, lstm_bih_, lstm_bhh_;
  std::array<ConvIds, 6> conv_;  // trunk 1, trunk 2, film0 conv1, film0 conv2, film1 ...
  std::array<BnIds, 6> bn_;      // same order as conv_
  std::array<LinIds, 2> film_gamma_, film_beta_;
  LinIds actor0_, actor2_, critic0_, critic2_;

  bool critic_trunk_gradient_ = true;
  const model::CrossProcessSum* across_ = nullptr;
  // The convolutions' Winograd transforms: F(4x4) [36,128,128] for batches, F(2x2)
  // [16,128,128] for one observation (ops/winograd.h, network_winograd_tile), and F(4x4) ones
  // of the input gradient, made at the first backward (a model that only acts has none).
  std::array<std::vector<float>, 6> winograd_, winograd_single_, winograd_grad_;
  model::WinogradTile batch_tile_ = model::network_winograd_tile(2, kChannels);
  int64_t batch_points() const { return model::winograd_points(batch_tile_); }
  void make_input_grad_transforms();
  // Scratch (grow-only).
  std::vector<float> dx_, dt1_, dt2_, dt3_, dt4_;
  std::vector<float> dgru_, dc_;
  std::vector<float> dpooled_, dh1_, dc1_, dmh_, dhead_, dhead2_, de_, dinemb_;
};

}  // namespace vlmhrl::skills
