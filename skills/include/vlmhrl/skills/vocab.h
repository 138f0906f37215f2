// The skill network's word vocabulary (docs/design/skill-network.md §1.1): missions are lower-cased
// and split into [a-z]+ words; ids start at 1 in order of first appearance; at most 99 words fit
// the 100-row word embedding (row 0 is never assigned). The vocabulary is saved with the model.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

namespace vlmhrl::skills {

class Vocab {
 public:
  static constexpr int kMaxSize = 100;  // rows of the word embedding

  // Words of a mission: lower-cased, maximal runs of [a-z].
  static std::vector<std::string> split(std::string_view text);

  // Id of a word, adding it when new. Throws std::runtime_error when the vocabulary is full.
  int32_t id(const std::string& word);
  // Id of a known word, or 0 when unknown (does not add).
  int32_t find(const std::string& word) const;
  // Appends the ids of the words of text (adding new words) to out; returns the count.
  int encode(std::string_view text, std::vector<int32_t>& out);
  int size() const { return static_cast<int>(words_.size()); }
  // Words in id order (id = index + 1).
  const std::vector<std::string>& words() const { return words_; }
  void clear();

  // JSON array of the words in id order, and back.
  std::string to_json() const;
  static Vocab from_json(std::string_view json);

 private:
  std::vector<std::string> words_;
  std::unordered_map<std::string, int32_t> ids_;
};

}  // namespace vlmhrl::skills
