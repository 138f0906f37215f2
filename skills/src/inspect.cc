#include "vlmhrl/skills/inspect.h"

#include <algorithm>
#include <stdexcept>
#include <string>
#include <vector>

#include "vlmhrl/model/ops/categorical.h"

namespace vlmhrl::skills {

namespace {

using nlohmann::json;

[[noreturn]] void bad(const std::string& field, const std::string& why) {
  throw std::invalid_argument("forward input: " + field + ": " + why);
}

const json& rows_of(const json& input, const char* field, std::size_t batch) {
  const json& rows = input.at(field);
  if (!rows.is_array() || (batch > 0 && rows.size() != batch))
    bad(field, "expected an array of " + std::to_string(batch) + " rows");
  return rows;
}

template <class T>
std::vector<T> row(const json& r, const std::string& field, std::size_t width) {
  if (!r.is_array() || (width > 0 && r.size() != width))
    bad(field, "expected a row of " + std::to_string(width) + " numbers");
  std::vector<T> out;
  for (const json& v : r) {
    if (!v.is_number()) bad(field, "not a number: " + v.dump());
    out.push_back(v.get<T>());
  }
  return out;
}

json rows_json(const std::vector<float>& data, int rows, int cols) {
  json out = json::array();
  for (int r = 0; r < rows; ++r)
    out.push_back(std::vector<float>(data.begin() + r * cols, data.begin() + (r + 1) * cols));
  return out;
}

}  // namespace

json forward_json(ACModel& net, const Vocab& vocab, const json& input) {
  if (!input.is_object()) bad("input", "expected a JSON object");
  if (!input.contains("observations")) bad("observations", "missing");
  const json& obs_rows = rows_of(input, "observations", 0);
  const int B = static_cast<int>(obs_rows.size());
  if (B == 0) bad("observations", "no rows");
  std::vector<uint8_t> obs;
  for (int b = 0; b < B; ++b) {
    const std::string where = "observations[" + std::to_string(b) + "]";
    for (int v : row<int>(obs_rows[b], where, kObsBytes)) {
      if (v < 0 || v > 255) bad(where, "values must be in [0, 255]");
      obs.push_back(static_cast<uint8_t>(v));
    }
  }
  std::vector<std::vector<int32_t>> words(B);
  if (input.contains("instruction_ids")) {
    const json& ids = rows_of(input, "instruction_ids", B);
    for (int b = 0; b < B; ++b) {
      const std::string where = "instruction_ids[" + std::to_string(b) + "]";
      words[b] = row<int32_t>(ids[b], where, 0);
      for (int32_t w : words[b])
        if (w < 0 || w >= kWordRows) bad(where, "ids must be in [0, 99]");
    }
  } else if (input.contains("instructions")) {
    const json& texts = rows_of(input, "instructions", B);
    for (int b = 0; b < B; ++b) {
      if (!texts[b].is_string()) bad("instructions", "expected strings");
      for (const std::string& w : Vocab::split(texts[b].get<std::string>()))
        words[b].push_back(vocab.find(w));
    }
  } else {
    bad("instruction_ids", "missing (or give \"instructions\" as text)");
  }
  int L = 0;
  for (int b = 0; b < B; ++b) {
    if (words[b].empty()) bad("instructions", "row " + std::to_string(b) + " has no word");
    L = std::max(L, static_cast<int>(words[b].size()));
  }
  std::vector<int32_t> instr(static_cast<std::size_t>(B) * L, 0), lens(B);
  for (int b = 0; b < B; ++b) {
    std::copy(words[b].begin(), words[b].end(), instr.begin() + b * L);
    lens[b] = static_cast<int32_t>(words[b].size());
  }
  std::vector<float> memory, mask;
  if (input.contains("memory")) {
    const json& m = rows_of(input, "memory", B);
    for (int b = 0; b < B; ++b) {
      const auto r = row<float>(m[b], "memory[" + std::to_string(b) + "]", kMemorySize);
      memory.insert(memory.end(), r.begin(), r.end());
    }
  }
  if (input.contains("mask")) mask = row<float>(input.at("mask"), "mask", B);
  const bool batch_stats = input.value("batch_statistics", false);

  const StepInput in =
      StepInput::of(B, obs.data(), instr.data(), lens.data(), L,
                    memory.empty() ? nullptr : memory.data(), mask.empty() ? nullptr : mask.data());
  StepCache cache;
  net.forward(in, cache, batch_stats);

  std::vector<float> logp(static_cast<size_t>(B) * kNumActions);
  model::categorical_forward(model::TensorView(logp.data(), {B, kNumActions}), {}, {},
                             model::TensorView(cache.logits.data(), {B, kNumActions}), {});
  json out;
  out["logits"] = rows_json(cache.logits, B, kNumActions);
  out["log_probs"] = rows_json(logp, B, kNumActions);
  out["value"] = std::vector<float>(cache.value.begin(), cache.value.begin() + B);
  out["memory"] = rows_json(cache.memory_out, B, kMemorySize);
  return out;
}

}  // namespace vlmhrl::skills
