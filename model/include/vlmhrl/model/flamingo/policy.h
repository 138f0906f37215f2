// The Flamingo actor-critic high-level policy (docs/design/flamingo.md §3.5, §3.7,
// docs/design/high-level-policy.md §6.3, §6.4): the vision encoder and the Perceiver Resampler turn
// each image into latents; GPT-2 reads the history tokens with a gated cross-attention block after
// every `xattn.every`-th LM block (after blocks 0 and 3 for distilgpt2); the actor and critic read
// ln_f's output at the decision positions.
//
// Three ways to run it:
// 1. Training (update): encode_images() over all images of one or several episodes (the
//    BatchNorm batch), forward() per episode on its final history, then backward() per
//    episode from dlogits/dvalues (accumulating into the latents' gradient) and one
//    encode_backward() that carries the latents' gradient into the resampler and the vision
//    encoder. Parameter gradients accumulate in params(); frozen ones are skipped.
// 2. Full-recompute inference: the same forward without backward.
// 3. Incremental inference (rollouts, serving): an EpisodeState keeps every GPT-2 block's key/
//    value cache and every gated block's media keys/values; extend() encodes only the new
//    images and runs only the new tokens. Equal to a full recompute up to float rounding.
//
// A PPO update over a minibatch, in outline (every pass and the arena stay alive until the
// episode's backward is done):
//   FlamingoEncodePass enc;
//   TensorView lat = policy.encode_images(enc, images_of_all_episodes, media_index, arena,
//                                         /*update_bn_stats=*/true);
//   TensorView dlat = arena.alloc_zero({lat.dim(0), lat.dim(1), lat.dim(2)});
//   for each episode e, whose images are rows [r, r + M) of lat:
//     FlamingoOutputs o = policy.forward(pass[e], episode[e], latents_slice(lat, r, M), arena);
//     // PPO terms (ops/ppo.h) give dlogp(a_k), dH_k and dV_k per decision k; then
//     categorical_backward(dlogits, dlogp, dH, o.logp, actions);  // ops/categorical.h
//     policy.backward(pass[e], dlogits, dV, latents_slice(dlat, r, M), arena);
//   policy.encode_backward(enc, dlat, arena);
//   clip_grad_norm(policy.params(), 0.5); adam.step(); policy.zero_grad();
//
// Action space: the actor covers heads.num_actions subgoals (84 = the full set,
// docs/design/high-level-policy.md §6.1). A task with a smaller subgoal set passes an action mask
// (one byte per action, nonzero = allowed): masked actions get probability exactly 0 and no
// gradient. An empty mask allows every action.
//
// BatchNorm (docs/design/high-level-policy.md §6.4): with vision.bn_mode = kBatchStats, images are
// normalised with the statistics of the encode_images() batch, so per-image latents depend on the
// batch (and the incremental path, which encodes only new images, differs from an update forward).
// With kRunningStats every image is encoded independently of its batch; then (with dropout 0)
// rollout log-probs equal update log-probs exactly.
#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "vlmhrl/model/arena.h"
#include "vlmhrl/model/flamingo/config.h"
#include "vlmhrl/model/flamingo/modules.h"
#include "vlmhrl/model/gpt2.h"
#include "vlmhrl/model/params.h"

namespace vlmhrl::model {

class SafetensorsFile;

// One episode's history as built by agent::HistoryBuilder (TokenizedHistory).
struct FlamingoEpisode {
  std::span<const int32_t> ids;                 // T token ids
  std::span<const uint8_t> media_locations;     // T flags; the number of ones = M images
  std::span<const int32_t> decision_positions;  // K positions read by the heads
  std::span<const uint8_t> action_mask;         // num_actions flags, or empty (all allowed)
};

// Outputs at the K decision positions (views into the arena of the call).
struct FlamingoOutputs {
  TensorView logits;   // [K,A], masked actions set to flamingo::kMaskedLogit
  TensorView logp;     // [K,A] log-probabilities
  TensorView entropy;  // [K]
  TensorView value;    // [K]
};

// Caches of encode_images() for encode_backward().
struct FlamingoEncodePass {
  flamingo::VisionEncoder::Pass vision;
  flamingo::PerceiverResampler::Pass resampler;
  TensorView latents;  // [N,L,d]
};

// Caches of one episode forward for backward().
struct FlamingoEpisodePass {
  Gpt2Pass lm;
  std::vector<flamingo::GatedCrossAttentionBlock::Pass> xattn;
  std::vector<int32_t> key_begin, key_end;
  std::vector<int32_t> decisions;
  std::vector<uint8_t> action_mask;
  TensorView latents;  // [M,L,d] as given
  TensorView hidden;   // [T,d] ln_f output
  TensorView dec;      // [K,d] hidden rows at the decision positions
  flamingo::ActorCriticHeads::Pass heads;
  FlamingoOutputs out;
};

// Images [first, first + count) of latents [N,L,d] (a view of the same data).
inline TensorView latents_slice(TensorView latents, int64_t first, int64_t count) {
  const int64_t L = latents.dim(1);
  return latents.row_range(first * L, (first + count) * L).reshape({count, L, latents.dim(2)});
}

// Per-episode state for incremental inference.
struct FlamingoEpisodeState {
  Gpt2KvCache lm;
  std::vector<FloatBuffer> media_kv;  // per gated block: [rows >= num_media*L, 2I], grown on demand
  int64_t max_media = 0;
  int64_t num_media = 0;  // images added so far
  int64_t tau = 0;        // media locations among the tokens so far
  int64_t tokens() const { return lm.length; }
  // Bytes its buffers hold (what an episode cache entry costs).
  size_t bytes() const {
    size_t n = 0;
    for (const FloatBuffer& b : lm.kv) n += b.size() * sizeof(float);
    for (const FloatBuffer& b : media_kv) n += b.size() * sizeof(float);
    return n;
  }
  void reset() {
    lm.reset();
    num_media = 0;
    tau = 0;
  }
};

class FlamingoPolicy {
 public:
  // Registers every parameter and initialises them from `seed`: the LM with Hugging Face
  // random init (docs/design/gpt2.md §4.5), the Flamingo modules with PyTorch defaults, the heads
  // with BabyAI init, the gates at 0. For kTuneAll / kFrozenAll call import_lm() next.
  explicit FlamingoPolicy(const FlamingoConfig& config, uint64_t seed = 1);
  FlamingoPolicy(const FlamingoPolicy&) = delete;
  FlamingoPolicy& operator=(const FlamingoPolicy&) = delete;
  ~FlamingoPolicy();

  // Creates the policy for config.lm_mode: kRandomInit needs no checkpoint; kTuneAll and
  // kFrozenAll import `lm_checkpoint` (a Hugging Face GPT-2/DistilGPT2 model.safetensors or a
  // save_gpt2 file) and kFrozenAll freezes the LM. Throws if a checkpoint is required but empty.
  static std::unique_ptr<FlamingoPolicy> create(const FlamingoConfig& config,
                                                const std::filesystem::path& lm_checkpoint = {},
                                                uint64_t seed = 1);

  const FlamingoConfig& config() const { return config_; }
  ParamStore& params() { return store_; }
  const ParamStore& params() const { return store_; }
  Gpt2& lm() { return *lm_; }
  const flamingo::VisionEncoder& vision() const { return vision_; }
  flamingo::VisionEncoder& vision() { return vision_; }
  const flamingo::PerceiverResampler& resampler() const { return resampler_; }
  const std::vector<flamingo::GatedCrossAttentionBlock>& xattn() const { return xattn_; }
  // Gated block index after LM block i, or -1.
  int xattn_after(int lm_block) const;

  // Loads GPT-2 weights into the LM (load_gpt2_weights) and applies config.lm_mode's
  // freezing (kFrozenAll: every "lm." parameter frozen).
  void import_lm(const SafetensorsFile& file);
  // Freezes/unfreezes the LM according to config.lm_mode (called by import_lm and create).
  void apply_lm_mode();
  // Parameter counts per part (all parameters, frozen or not).
  int64_t num_parameters(std::string_view prefix) const;
  // Zeroes the gradients of the trainable parameters only, and of the token embedding only the
  // rows this policy's backward() wrote since the last call (the first call zeroes everything).
  // Much cheaper than params().zero_grad() when the LM is frozen or its 50257-row embedding
  // gradient is sparse. Gradients written by other code into lm.wte must be cleared with
  // params().zero_grad().
  void zero_grad();
  // Token-embedding rows (ids, unsorted, possibly repeated) whose gradient backward() wrote
  // since the last zero_grad(); every other lm.wte gradient row is zero after zero_grad().
  std::span<const int32_t> wte_rows_written() const { return wte_rows_; }
  // Rows whose gradient was written outside backward() (the sum of several processes'
  // gradients), so that zero_grad() clears them too.
  void note_wte_rows_written(std::span<const int32_t> rows) {
    wte_rows_.insert(wte_rows_.end(), rows.begin(), rows.end());
  }

  // ---- images -> latents ------------------------------------------------------------------
  // images: N * config().image_bytes() bytes; media_index[i]: image i's 0-based position in its
  // episode (its media_pos_emb row; must be < num_media_embeds). Returns latents [N,L,d].
  // BatchNorm follows config().vision.bn_mode; update_bn_stats moves the running statistics
  // toward this batch (use it in training passes only).
  // Without update_bn_stats the call is read-only (safe to run concurrently).
  TensorView encode_images(FlamingoEncodePass& pass, std::span<const uint8_t> images,
                           std::span<const int32_t> media_index, Arena& arena,
                           bool update_bn_stats = false) const;
  // Running BatchNorm statistics of a training batch split over processes (kRunningStats):
  // each process encodes its share with update_bn_stats = false (a default pass when it has no
  // image), then calls this with `sum`, which adds a buffer over the processes in place. The
  // statistics move as one encode_images(update_bn_stats = true) over the whole batch would,
  // up to the order of the additions.
  void update_bn_stats_shared(const FlamingoEncodePass& pass,
                              const std::function<void(std::span<double>)>& sum);
  // dlatents [N,L,d] -> resampler and vision parameter gradients.
  void encode_backward(FlamingoEncodePass& pass, TensorView dlatents, Arena& arena);

  // ---- one episode ------------------------------------------------------------------------
  // latents [M,L,d] (M = ones in media_locations; the episode's images in order). Reads the
  // heads at the decision positions. `train` enables the LM's dropout (config.lm *_pdrop).
  FlamingoOutputs forward(FlamingoEpisodePass& pass, const FlamingoEpisode& episode,
                          TensorView latents, Arena& arena, bool train = false,
                          uint64_t dropout_seed = 0) const;
  // Hidden states [T,d] only (no heads); decisions may be empty.
  TensorView hidden(FlamingoEpisodePass& pass, std::span<const int32_t> ids,
                    std::span<const uint8_t> media_locations, TensorView latents,
                    Arena& arena) const;
  // dlogits [K,A] and dvalue [K] (either may be empty) -> every parameter gradient;
  // dlatents [M,L,d] += the latents' gradient (may be empty to stop there).
  void backward(FlamingoEpisodePass& pass, TensorView dlogits, TensorView dvalue,
                TensorView dlatents, Arena& arena);

  // ---- incremental inference --------------------------------------------------------------
  FlamingoEpisodeState make_state(int64_t max_tokens, int64_t max_media) const;
  // Encodes new_images (count = ones in new_media_locations, in order; BatchNorm as in
  // encode_images without updating statistics), then runs new_ids through the model and
  // returns the heads' outputs at the last new token ([1,A], [1], [1]).
  // Read-only on the policy: several threads may extend different states concurrently, each
  // with its own arena.
  FlamingoOutputs extend(FlamingoEpisodeState& state, std::span<const uint8_t> new_images,
                         std::span<const int32_t> new_ids,
                         std::span<const uint8_t> new_media_locations,
                         std::span<const uint8_t> action_mask, Arena& arena) const;
  // The same from latents computed elsewhere (e.g. cached per image): new_latents [m,L,d].
  FlamingoOutputs extend_latents(FlamingoEpisodeState& state, TensorView new_latents,
                                 std::span<const int32_t> new_ids,
                                 std::span<const uint8_t> new_media_locations,
                                 std::span<const uint8_t> action_mask, Arena& arena) const;

  // ---- checkpoints -------------------------------------------------------------------------
  // One safetensors file: every parameter by name ("lm.h.0...", "vision...", "resampler...",
  // "xattn.N...", "actor...", "critic..."), the BatchNorm running statistics
  // ("vision.bnK.running_mean/var"), __metadata__ {"format": "vlmhrl-flamingo",
  // "config": FlamingoConfig JSON} plus `metadata`.
  void save(const std::filesystem::path& path,
            const std::map<std::string, std::string>& metadata = {}) const;
  // Loads weights and BN statistics (the file's config must equal this policy's, except
  // lm_mode); then applies this policy's lm_mode freezing.
  void load(const SafetensorsFile& file);
  // Builds a policy from a checkpoint (config from __metadata__["config"]).
  static std::unique_ptr<FlamingoPolicy> from_checkpoint(const std::filesystem::path& path);
  static FlamingoConfig config_from_checkpoint(const SafetensorsFile& file);

 private:
  FlamingoOutputs heads_forward(FlamingoEpisodePass& pass, TensorView dec,
                                std::span<const uint8_t> mask, Arena& arena) const;

  FlamingoConfig config_;
  ParamStore store_;
  std::vector<int32_t> wte_rows_;     // token ids whose embedding gradient rows were written
  bool wte_rows_tracked_ = false;     // false until the first zero_grad()
  std::vector<bool> frozen_at_zero_;  // per parameter, frozen at the last zero_grad()
  std::unique_ptr<Gpt2> lm_;
  flamingo::VisionEncoder vision_;
  flamingo::PerceiverResampler resampler_;
  std::vector<flamingo::GatedCrossAttentionBlock> xattn_;
  flamingo::ActorCriticHeads heads_;
};

}  // namespace vlmhrl::model
