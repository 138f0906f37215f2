// A tiny Flamingo configuration for fast agent tests (same structure as `small`, far narrower).
#pragma once

#include "vlmhrl/model/flamingo/config.h"

namespace vlmhrl::agent::testing {

inline void make_tiny(model::FlamingoConfig& c) {
  c.lm.n_layer = 2;
  c.lm.n_embd = 32;
  c.lm.n_head = 2;
  c.vision.width = 16;
  c.resampler.depth = 1;
  c.resampler.heads = 2;
  c.resampler.dim_head = 16;
  c.resampler.num_latents = 4;
  c.resampler.num_media_embeds = 129;
  c.xattn.every = 1;
  c.xattn.heads = 2;
  c.xattn.dim_head = 16;
  c.heads.hidden = 16;
}

inline model::FlamingoConfig tiny_config(model::BnMode bn = model::BnMode::kRunningStats) {
  model::FlamingoConfig c = model::FlamingoConfig::small();
  make_tiny(c);
  c.vision.bn_mode = bn;
  return c;
}

}  // namespace vlmhrl::agent::testing
