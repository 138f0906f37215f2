// GPT-2 byte-level BPE tokenizer (docs/design/gpt2.md §4.6): encoder.json + vocab.bpe, encode and
// decode.
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace vlmhrl::model {

// Splits text into the pieces of the GPT-2 pre-tokeniser pattern
//   's|'t|'re|'ve|'m|'ll|'d| ?\p{L}+| ?\p{N}+| ?[^\s\p{L}\p{N}]+|\s+(?!\S)|\s+
// (leftmost-first alternation, greedy, findall order). Pieces are views into `text`.
// Bytes that are not valid UTF-8 count as one code point each of class "other", so the pieces
// always concatenate back to the input.
std::vector<std::string_view> gpt2_pretokenize(std::string_view text);

class BpeTokenizer {
 public:
  static constexpr int32_t kEndOfText = 50256;  // "<|endoftext|>", never produced by encode()

  // Loads `encoder.json` and `vocab.bpe` from a folder.
  static BpeTokenizer from_dir(const std::filesystem::path& dir);
  static BpeTokenizer from_files(const std::filesystem::path& encoder_json,
                                 const std::filesystem::path& vocab_bpe);
  // The assets shipped in model/assets/gpt2 (compile definition VLMHRL_GPT2_ASSETS).
  static std::filesystem::path default_dir();
  static BpeTokenizer from_default_dir() { return from_dir(default_dir()); }

  BpeTokenizer(BpeTokenizer&&) noexcept;
  BpeTokenizer& operator=(BpeTokenizer&&) noexcept;
  ~BpeTokenizer();

  // Token ids of `text` (UTF-8). Thread-safe (const, no caches).
  std::vector<int32_t> encode(std::string_view text) const;
  // Appends the ids of `text` to `out`.
  void encode_append(std::string_view text, std::vector<int32_t>& out) const;

  // Raw bytes of the tokens, concatenated (may end inside a UTF-8 sequence).
  std::string decode_bytes(std::span<const int32_t> ids) const;
  // decode_bytes() then UTF-8 with invalid sequences replaced by U+FFFD.
  std::string decode(std::span<const int32_t> ids) const;

  int32_t vocab_size() const;
  // The token's string as written in encoder.json (byte-level symbols, e.g. "Ġthe").
  const std::string& token_string(int32_t id) const;
  // Id of a token string from encoder.json, or -1.
  int32_t token_id(std::string_view token_string) const;
  int32_t num_merges() const;

 private:
  struct Impl;
  explicit BpeTokenizer(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

// Byte -> code point map of the byte-level BPE (bytes_to_unicode, docs/design/gpt2.md §4.6).
uint32_t gpt2_byte_to_code_point(uint8_t byte);

// Replaces invalid UTF-8 sequences by U+FFFD (one per maximal invalid subpart).
std::string utf8_sanitize(std::string_view bytes);

}  // namespace vlmhrl::model
