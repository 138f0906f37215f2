// Skill checkpoints (safetensors): every parameter and BatchNorm running statistic by name,
// and in __metadata__ the word vocabulary ("vocab", a JSON array in id order), the network
// config ("config", JSON) and the skill's provenance (skill, level, frames, ...).
// Training checkpoints add the Adam moments ("adam.m", "adam.v", flat) and the counters.
// Files are written atomically (temporary file in the same folder, then rename).
#pragma once

#include <filesystem>
#include <map>
#include <string>

#include "vlmhrl/model/optim.h"
#include "vlmhrl/skills/acmodel.h"
#include "vlmhrl/skills/vocab.h"

namespace vlmhrl::skills {

using Metadata = std::map<std::string, std::string>;

// The network config recorded in every checkpoint.
std::string acmodel_config_json();

// Writes weights + running statistics + vocab + metadata; with adam, also its state.
void save_checkpoint(const std::filesystem::path& path, ACModel& model, const Vocab& vocab,
                     const Metadata& metadata, model::Adam* adam = nullptr);

// Loads a checkpoint into model (and adam when given and present); returns the metadata and
// the vocabulary. Throws naming the file when a tensor is missing or mis-shaped, or the
// config differs from this network's.
Metadata load_checkpoint(const std::filesystem::path& path, ACModel& model, Vocab& vocab,
                         model::Adam* adam = nullptr);

}  // namespace vlmhrl::skills
