// The parts of model/ that agent's users hold: the high-level policy, its configuration and
// language-model mode, the tokenizer, checkpoint files, the optimizer and the scratch arena.
// The server's adapter (server/app) names them through agent, so that it depends on agent
// alone and a change of engine stays behind this header.
#pragma once

#include "vlmhrl/model/arena.h"
#include "vlmhrl/model/bpe_tokenizer.h"
#include "vlmhrl/model/flamingo/config.h"
#include "vlmhrl/model/flamingo/policy.h"
#include "vlmhrl/model/optim.h"
#include "vlmhrl/model/safetensors.h"

namespace vlmhrl::agent {

using model::Adam;
using model::AdamConfig;
using model::Arena;
using model::BpeTokenizer;
using model::FlamingoConfig;
using model::FlamingoPolicy;
using model::LmMode;
using model::SafetensorsFile;
using model::VisionInput;

}  // namespace vlmhrl::agent
