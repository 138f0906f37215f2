#include "vlmhrl/skills/vocab.h"

#include <nlohmann/json.hpp>
#include <stdexcept>

namespace vlmhrl::skills {

std::vector<std::string> Vocab::split(std::string_view text) {
  std::vector<std::string> words;
  std::string cur;
  for (char ch : text) {
    char c = (ch >= 'A' && ch <= 'Z') ? static_cast<char>(ch - 'A' + 'a') : ch;
    if (c >= 'a' && c <= 'z') {
      cur.push_back(c);
    } else if (!cur.empty()) {
      words.push_back(std::move(cur));
      cur.clear();
    }
  }
  if (!cur.empty()) words.push_back(std::move(cur));
  return words;
}

int32_t Vocab::id(const std::string& word) {
  auto it = ids_.find(word);
  if (it != ids_.end()) return it->second;
  if (static_cast<int>(words_.size()) + 1 >= kMaxSize) {
    throw std::runtime_error("vocab: full (" + std::to_string(kMaxSize - 1) +
                             " words), cannot add '" + word + "'");
  }
  words_.push_back(word);
  const int32_t id = static_cast<int32_t>(words_.size());
  ids_.emplace(word, id);
  return id;
}

int32_t Vocab::find(const std::string& word) const {
  auto it = ids_.find(word);
  return it == ids_.end() ? 0 : it->second;
}

int Vocab::encode(std::string_view text, std::vector<int32_t>& out) {
  int n = 0;
  for (const std::string& w : split(text)) {
    out.push_back(id(w));
    ++n;
  }
  return n;
}

void Vocab::clear() {
  words_.clear();
  ids_.clear();
}

std::string Vocab::to_json() const {
  return nlohmann::json(words_).dump();
}

Vocab Vocab::from_json(std::string_view json) {
  const auto j = nlohmann::json::parse(json);
  if (!j.is_array()) throw std::runtime_error("vocab: metadata is not a JSON array");
  Vocab v;
  for (const auto& w : j) v.id(w.get<std::string>());
  return v;
}

}  // namespace vlmhrl::skills
