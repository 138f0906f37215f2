// FlamingoPolicy: construction, LM modes, encode, the episode forward/backward and the
// incremental path (docs/design/flamingo.md §3.5, §3.7, docs/design/high-level-policy.md §6.4).
#include "vlmhrl/model/flamingo/policy.h"

#include <algorithm>
#include <stdexcept>

#include "common.h"
#include "vlmhrl/model/safetensors.h"

namespace vlmhrl::model {

namespace {
int64_t count_ones(std::span<const uint8_t> flags) {
  int64_t n = 0;
  for (const uint8_t f : flags) n += f != 0;
  return n;
}
}  // namespace

FlamingoPolicy::FlamingoPolicy(const FlamingoConfig& config, uint64_t seed) : config_(config) {
  config_.validate();
  const int64_t d = config_.d();
  lm_ = std::make_unique<Gpt2>(config_.lm, store_, "lm.");
  vision_.register_params(store_, "vision", d, config_.vision);
  resampler_.register_params(store_, "resampler", d, config_.resampler);
  xattn_.resize(static_cast<size_t>(config_.num_xattn_blocks()));
  for (size_t g = 0; g < xattn_.size(); ++g)
    xattn_[g].register_params(store_, "xattn." + std::to_string(g), d, config_.xattn);
  heads_.register_params(store_, "", d, config_.heads);
  store_.finalize();
  // Independent streams per part, so changing one part's size leaves the others' init alone.
  uint64_t s = seed;
  Rng lm_rng(splitmix64(s)), vision_rng(splitmix64(s)), resampler_rng(splitmix64(s));
  Rng xattn_rng(splitmix64(s)), heads_rng(splitmix64(s));
  lm_->init_random(lm_rng);
  vision_.init(vision_rng);
  resampler_.init(resampler_rng);
  for (auto& x : xattn_) x.init(xattn_rng);
  heads_.init(heads_rng);
  apply_lm_mode();
}

FlamingoPolicy::~FlamingoPolicy() = default;

std::unique_ptr<FlamingoPolicy> FlamingoPolicy::create(const FlamingoConfig& config,
                                                       const std::filesystem::path& lm_checkpoint,
                                                       uint64_t seed) {
  auto p = std::make_unique<FlamingoPolicy>(config, seed);
  if (config.lm_mode != LmMode::kRandomInit) {
    if (lm_checkpoint.empty())
      throw std::invalid_argument("flamingo: lm_mode " + std::string(to_string(config.lm_mode)) +
                                  " needs a GPT-2 checkpoint (model.safetensors)");
    p->import_lm(SafetensorsFile::open(lm_checkpoint));
  }
  return p;
}

int FlamingoPolicy::xattn_after(int lm_block) const {
  const int every = config_.xattn.every;
  return lm_block % every == 0 ? lm_block / every : -1;
}

void FlamingoPolicy::import_lm(const SafetensorsFile& file) {
  load_gpt2_weights(file, *lm_);
  apply_lm_mode();
}

void FlamingoPolicy::apply_lm_mode() {
  store_.set_frozen_prefix("lm.", config_.lm_mode == LmMode::kFrozenAll);
}

int64_t FlamingoPolicy::num_parameters(std::string_view prefix) const {
  int64_t n = 0;
  for (const ParamInfo& p : store_.infos())
    if (std::string_view(p.name).starts_with(prefix)) n += p.numel;
  return n;
}

// ---- images -> latents ----------------------------------------------------------------------

TensorView FlamingoPolicy::encode_images(FlamingoEncodePass& pass, std::span<const uint8_t> images,
                                         std::span<const int32_t> media_index, Arena& arena,
                                         bool update_bn_stats) const {
  const int64_t N = static_cast<int64_t>(media_index.size());
  TensorView tokens =
      vision_.forward(pass.vision, images, N, config_.vision.bn_mode == BnMode::kBatchStats,
                      update_bn_stats, arena);
  pass.latents = resampler_.forward(pass.resampler, tokens, media_index, arena);
  return pass.latents;
}

void FlamingoPolicy::encode_backward(FlamingoEncodePass& pass, TensorView dlatents, Arena& arena) {
  const int64_t N = pass.vision.N;
  TensorView dtokens = arena.alloc_zero({N, FlamingoConfig::kTokensPerImage, config_.d()});
  resampler_.backward(pass.resampler, dlatents, dtokens, arena);
  vision_.backward(pass.vision, dtokens, arena);
}

// ---- one episode ----------------------------------------------------------------------------

TensorView FlamingoPolicy::hidden(FlamingoEpisodePass& pass, std::span<const int32_t> ids,
                                  std::span<const uint8_t> media_locations, TensorView latents,
                                  Arena& arena) const {
  const int64_t T = static_cast<int64_t>(ids.size()), d = config_.d();
  const int64_t L = config_.resampler.num_latents;
  if (static_cast<int64_t>(media_locations.size()) != T)
    throw std::invalid_argument("flamingo: " + std::to_string(media_locations.size()) +
                                " media locations for " + std::to_string(T) + " tokens");
  const int64_t M = count_ones(media_locations);
  if (M > 0) check_shape("flamingo forward", "latents", latents, {M, L, d});
  pass.latents = M > 0 ? latents : TensorView{};
  flamingo::media_key_ranges_from(media_locations, 0, M, L, config_.xattn.media_mode,
                                  pass.key_begin, pass.key_end);
  TensorView media = M > 0 ? latents.reshape({M * L, d}) : TensorView{};
  pass.xattn.resize(xattn_.size());
  TensorView h = lm_->embed(pass.lm, ids, arena);
  for (int i = 0; i < config_.lm.n_layer; ++i) {
    h = lm_->block(i, pass.lm, h, arena);
    const int g = xattn_after(i);
    if (g >= 0) h = xattn_[g].forward(pass.xattn[g], h, media, pass.key_begin, pass.key_end, arena);
  }
  pass.hidden = lm_->final_ln(pass.lm, h, arena);
  return pass.hidden;
}

FlamingoOutputs FlamingoPolicy::heads_forward(FlamingoEpisodePass& pass, TensorView dec,
                                              std::span<const uint8_t> mask, Arena& arena) const {
  const int64_t K = dec.dim(0), A = config_.heads.num_actions;
  if (!mask.empty() && static_cast<int64_t>(mask.size()) != A)
    throw std::invalid_argument("flamingo: action mask has " + std::to_string(mask.size()) +
                                " entries, the actor has " + std::to_string(A) + " actions");
  pass.action_mask.assign(mask.begin(), mask.end());
  pass.dec = dec;
  heads_.forward(pass.heads, dec, arena);
  FlamingoOutputs& o = pass.out;
  o.logits = pass.heads.logits;
  flamingo::apply_action_mask(o.logits, mask);
  o.logp = arena.alloc({K, A});
  o.entropy = arena.alloc({K});
  categorical_forward(o.logp, {}, o.entropy, o.logits, {});
  o.value = pass.heads.value.reshape({K});
  return o;
}

FlamingoOutputs FlamingoPolicy::forward(FlamingoEpisodePass& pass, const FlamingoEpisode& episode,
                                        TensorView latents, Arena& arena, bool train,
                                        uint64_t dropout_seed) const {
  pass.lm.train = train;
  pass.lm.dropout_seed = dropout_seed;
  TensorView hid = hidden(pass, episode.ids, episode.media_locations, latents, arena);
  const int64_t T = hid.dim(0), d = config_.d();
  const int64_t K = static_cast<int64_t>(episode.decision_positions.size());
  if (K == 0) throw std::invalid_argument("flamingo: no decision positions");
  pass.decisions.assign(episode.decision_positions.begin(), episode.decision_positions.end());
  TensorView dec = arena.alloc({K, d});
  for (int64_t k = 0; k < K; ++k) {
    const int32_t t = pass.decisions[k];
    if (t < 0 || t >= T)
      throw std::invalid_argument("flamingo: decision position " + std::to_string(t) +
                                  " outside [0, " + std::to_string(T) + ")");
    std::memcpy(dec.data + k * d, hid.data + t * d, sizeof(float) * d);
  }
  return heads_forward(pass, dec, episode.action_mask, arena);
}

void FlamingoPolicy::backward(FlamingoEpisodePass& pass, TensorView dlogits, TensorView dvalue,
                              TensorView dlatents, Arena& arena) {
  if (pass.dec.empty() || pass.hidden.empty())
    throw std::invalid_argument("flamingo: backward without a forward");
  const int64_t K = pass.dec.dim(0), d = config_.d(), A = config_.heads.num_actions;
  const int64_t T = pass.hidden.dim(0), L = config_.resampler.num_latents;
  TensorView dlog;
  if (!dlogits.empty()) {
    check_shape("flamingo backward", "dlogits", dlogits, {K, A});
    // Masked logits are constants: their gradient stops here.
    dlog = flamingo::detail::copy_of(dlogits, arena);
    if (!pass.action_mask.empty())
      for (int64_t k = 0; k < K; ++k)
        for (int64_t a = 0; a < A; ++a)
          if (!pass.action_mask[a]) dlog.data[k * A + a] = 0.0f;
  }
  if (!dvalue.empty()) check_numel("flamingo backward", "dvalue", dvalue, K);
  TensorView ddec = arena.alloc_zero({K, d});
  heads_.backward(pass.heads, dlog, dvalue, ddec, arena);
  TensorView dhidden = arena.alloc_zero({T, d});
  for (int64_t k = 0; k < K; ++k) {
    float* dst = dhidden.data + static_cast<int64_t>(pass.decisions[k]) * d;
    const float* src = ddec.data + k * d;
    for (int64_t c = 0; c < d; ++c) dst[c] += src[c];
  }
  const int64_t M = pass.latents.empty() ? 0 : pass.latents.dim(0);
  TensorView dmedia;
  if (!dlatents.empty() && M > 0) {
    check_shape("flamingo backward", "dlatents", dlatents, {M, L, d});
    dmedia = dlatents.reshape({M * L, d});
  }
  TensorView dh = lm_->final_ln_backward(pass.lm, dhidden, arena);
  for (int i = config_.lm.n_layer - 1; i >= 0; --i) {
    const int g = xattn_after(i);
    if (g >= 0) dh = xattn_[g].backward(pass.xattn[g], dh, dmedia, arena);
    dh = lm_->block_backward(i, pass.lm, dh, arena);
  }
  lm_->embed_backward(pass.lm, dh, arena);
  if (!store_.frozen(store_.at("lm.wte.weight")))
    wte_rows_.insert(wte_rows_.end(), pass.lm.ids.begin(), pass.lm.ids.end());
}

void FlamingoPolicy::update_bn_stats_shared(const FlamingoEncodePass& pass,
                                            const std::function<void(std::span<double>)>& sum) {
  if (config_.vision.bn_mode != BnMode::kRunningStats)
    throw std::logic_error(
        "flamingo: statistics shared over processes need running-statistics BatchNorm");
  const auto W = static_cast<size_t>(config_.vision.width);
  // [2W] channel sums, then the row count.
  std::vector<double> s(2 * W + 1, 0.0);
  vision_.running_stats_sums(pass.vision, std::span<double>(s).first(2 * W));
  s[2 * W] = static_cast<double>(flamingo::VisionEncoder::running_stats_rows(pass.vision));
  sum(s);
  const auto rows = static_cast<int64_t>(s[2 * W]);
  std::vector<double> mean(2 * W), sq(2 * W, 0.0);
  for (size_t c = 0; c < 2 * W; ++c) mean[c] = s[c] / static_cast<double>(rows);
  vision_.running_stats_sq_dev(pass.vision, mean, sq);
  sum(sq);
  vision_.update_running_stats(mean, sq, rows);
}

void FlamingoPolicy::zero_grad() {
  const ParamStore::Id wte = store_.at("lm.wte.weight");
  // A parameter frozen at the previous call may hold stale gradients: clear it in full.
  if (frozen_at_zero_.size() != store_.count()) frozen_at_zero_.assign(store_.count(), true);
  for (size_t id = 0; id < store_.count(); ++id) {
    const auto i = static_cast<ParamStore::Id>(id);
    TensorView g = store_.grad(i);
    const bool was_frozen = frozen_at_zero_[id];
    frozen_at_zero_[id] = g.empty();
    if (g.empty()) continue;  // frozen
    if (i == wte && wte_rows_tracked_ && !was_frozen) {
      const int64_t C = g.cols();
      std::sort(wte_rows_.begin(), wte_rows_.end());
      wte_rows_.erase(std::unique(wte_rows_.begin(), wte_rows_.end()), wte_rows_.end());
      for (const int32_t r : wte_rows_) std::memset(g.data + r * C, 0, sizeof(float) * C);
    } else {
      std::memset(g.data, 0, sizeof(float) * static_cast<size_t>(g.numel()));
    }
  }
  wte_rows_.clear();
  wte_rows_tracked_ = true;
}

// ---- incremental inference ----------------------------------------------------------------

FlamingoEpisodeState FlamingoPolicy::make_state(int64_t max_tokens, int64_t max_media) const {
  if (max_media < 0 || max_media > config_.resampler.num_media_embeds)
    throw std::invalid_argument("flamingo: max_media " + std::to_string(max_media) +
                                " outside [0, num_media_embeds=" +
                                std::to_string(config_.resampler.num_media_embeds) + "]");
  FlamingoEpisodeState s;
  s.lm = lm_->make_kv_cache(max_tokens);
  s.max_media = max_media;
  s.media_kv.resize(xattn_.size());  // rows are added as images arrive
  return s;
}

FlamingoOutputs FlamingoPolicy::extend(FlamingoEpisodeState& state,
                                       std::span<const uint8_t> new_images,
                                       std::span<const int32_t> new_ids,
                                       std::span<const uint8_t> new_media_locations,
                                       std::span<const uint8_t> action_mask, Arena& arena) const {
  const int64_t m = count_ones(new_media_locations);
  if (static_cast<int64_t>(new_images.size()) != m * config_.image_bytes())
    throw std::invalid_argument("flamingo extend: " + std::to_string(new_images.size()) +
                                " image bytes for " + std::to_string(m) + " new media locations");
  TensorView latents;
  if (m > 0) {
    std::vector<int32_t> index(static_cast<size_t>(m));
    for (int64_t k = 0; k < m; ++k) index[k] = static_cast<int32_t>(state.num_media + k);
    FlamingoEncodePass ep;
    latents = encode_images(ep, new_images, index, arena, false);
  }
  return extend_latents(state, latents, new_ids, new_media_locations, action_mask, arena);
}

FlamingoOutputs FlamingoPolicy::extend_latents(FlamingoEpisodeState& state, TensorView new_latents,
                                               std::span<const int32_t> new_ids,
                                               std::span<const uint8_t> new_media_locations,
                                               std::span<const uint8_t> action_mask,
                                               Arena& arena) const {
  const int64_t Tn = static_cast<int64_t>(new_ids.size()), d = config_.d();
  const int64_t L = config_.resampler.num_latents;
  if (Tn == 0) throw std::invalid_argument("flamingo extend: no new tokens");
  if (static_cast<int64_t>(new_media_locations.size()) != Tn)
    throw std::invalid_argument("flamingo extend: " + std::to_string(new_media_locations.size()) +
                                " media locations for " + std::to_string(Tn) + " tokens");
  if (state.media_kv.size() != xattn_.size())
    throw std::invalid_argument("flamingo extend: state was not made by this policy");
  if (state.lm.length + Tn > state.lm.capacity)
    throw std::invalid_argument("flamingo extend: " + std::to_string(state.lm.length) + " + " +
                                std::to_string(Tn) + " tokens exceed the state's capacity " +
                                std::to_string(state.lm.capacity));
  const int64_t m = count_ones(new_media_locations);
  if (state.num_media + m > state.max_media)
    throw std::invalid_argument("flamingo extend: " + std::to_string(state.num_media + m) +
                                " images exceed the state's capacity " +
                                std::to_string(state.max_media));
  if (m > 0) check_shape("flamingo extend", "new_latents", new_latents, {m, L, d});
  std::vector<int32_t> kb, ke;
  flamingo::media_key_ranges_from(new_media_locations, state.tau, state.num_media + m, L,
                                  config_.xattn.media_mode, kb, ke);
  // Append the new media's keys/values to every gated block's cache.
  for (size_t g = 0; g < xattn_.size() && m > 0; ++g) {
    const int64_t I2 = 2 * xattn_[g].attn().inner();
    state.media_kv[g].reserve(static_cast<size_t>((state.num_media + m) * L * I2),
                              static_cast<size_t>(state.num_media * L * I2));
    TensorView dst(state.media_kv[g].data() + state.num_media * L * I2, {m * L, I2});
    xattn_[g].attn().media_kv(dst, new_latents.reshape({m * L, d}));
  }
  state.num_media += m;
  const int64_t Mk = state.num_media * L;
  Gpt2Pass sp;
  TensorView h = lm_->embed(sp, new_ids, arena, state.lm.length);
  for (int i = 0; i < config_.lm.n_layer; ++i) {
    h = lm_->block_cached(i, state.lm, h, arena);
    const int g = xattn_after(i);
    if (g >= 0) {
      const int64_t I2 = 2 * xattn_[g].attn().inner();
      TensorView kv = Mk > 0 ? TensorView(state.media_kv[g].data(), {Mk, I2}) : TensorView{};
      h = xattn_[g].forward_kv(h, kv, kb, ke, arena);
    }
  }
  Gpt2::commit(state.lm, Tn);
  state.tau += m;
  TensorView hid = lm_->final_ln(sp, h, arena);
  FlamingoEpisodePass pass;
  return heads_forward(pass, hid.row_range(Tn - 1, Tn), action_mask, arena);
}

}  // namespace vlmhrl::model
