#include "vlmhrl/model/bpe_tokenizer.h"

#include <algorithm>
#include <array>
#include <cstring>
#include <fstream>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <unordered_map>

#include "unicode_tables.h"

#ifndef VLMHRL_GPT2_ASSETS
#define VLMHRL_GPT2_ASSETS "model/assets/gpt2"
#endif

namespace vlmhrl::model {
namespace {

using unicode::CodePointClass;

// One step of UTF-8 decoding. On invalid input `ok` is false and `len` is the length of the
// maximal subpart of a valid sequence (at least 1), which is what gets one U+FFFD.
struct Utf8Step {
  uint32_t cp;
  int len;
  bool ok;
};

Utf8Step utf8_step(std::string_view s, size_t i) {
  const auto b = [&](size_t k) { return static_cast<uint8_t>(s[k]); };
  const uint8_t c0 = b(i);
  if (c0 < 0x80) return {c0, 1, true};
  int need;
  uint32_t cp;
  uint8_t lo = 0x80, hi = 0xBF;  // allowed range of the second byte
  if (c0 >= 0xC2 && c0 <= 0xDF) {
    need = 1, cp = c0 & 0x1F;
  } else if (c0 >= 0xE0 && c0 <= 0xEF) {
    need = 2, cp = c0 & 0x0F;
    if (c0 == 0xE0) lo = 0xA0;  // overlong
    if (c0 == 0xED) hi = 0x9F;  // surrogates
  } else if (c0 >= 0xF0 && c0 <= 0xF4) {
    need = 3, cp = c0 & 0x07;
    if (c0 == 0xF0) lo = 0x90;  // overlong
    if (c0 == 0xF4) hi = 0x8F;  // > U+10FFFF
  } else {
    return {0, 1, false};
  }
  for (int k = 1; k <= need; ++k) {
    if (i + k >= s.size()) return {0, k, false};
    const uint8_t ck = b(i + k);
    const uint8_t klo = k == 1 ? lo : 0x80, khi = k == 1 ? hi : 0xBF;
    if (ck < klo || ck > khi) return {0, k, false};
    cp = (cp << 6) | (ck & 0x3F);
  }
  return {cp, need + 1, true};
}

// The text as code points with their byte offsets and classes.
struct CodePoints {
  std::vector<uint32_t> cp;
  std::vector<uint8_t> cls;
  std::vector<size_t> offset;  // size cp.size() + 1
};

void decode_code_points(std::string_view text, CodePoints& out) {
  out.cp.clear(), out.cls.clear(), out.offset.clear();
  size_t i = 0;
  while (i < text.size()) {
    const Utf8Step st = utf8_step(text, i);
    out.offset.push_back(i);
    if (st.ok) {
      out.cp.push_back(st.cp);
      out.cls.push_back(unicode::classify(st.cp));
      i += st.len;
    } else {  // one invalid byte: its own unit, class "other"
      out.cp.push_back(0xFFFFFFFFu);
      out.cls.push_back(unicode::kOther);
      i += 1;
    }
  }
  out.offset.push_back(text.size());
}

// Length in code points of the pattern match starting at code point i (always >= 1).
size_t match_length(const CodePoints& c, size_t i) {
  const size_t n = c.cp.size();
  const auto cp = [&](size_t k) { return k < n ? c.cp[k] : 0xFFFFFFFFu; };
  const auto cls = [&](size_t k) { return k < n ? c.cls[k] : uint8_t{0xFF}; };
  // 's|'t|'re|'ve|'m|'ll|'d (case-sensitive, ASCII apostrophe)
  if (cp(i) == '\'') {
    const uint32_t a = cp(i + 1), b = cp(i + 2);
    if (a == 's' || a == 't' || a == 'm' || a == 'd') return 2;
    if ((a == 'r' && b == 'e') || (a == 'v' && b == 'e') || (a == 'l' && b == 'l')) return 3;
  }
  // ` ?\p{L}+`, ` ?\p{N}+`, ` ?[^\s\p{L}\p{N}]+`: optional ASCII space, then a run of one class.
  const size_t start = cp(i) == ' ' ? i + 1 : i;
  for (int pass = 0; pass < 2; ++pass) {
    const size_t s = pass == 0 ? start : i;  // with the space first, then without
    if (s >= n) continue;
    const uint8_t k = cls(s);
    if (k == unicode::kSpace) continue;
    size_t e = s + 1;
    while (e < n && cls(e) == k) ++e;
    return e - i;
  }
  // `\s+(?!\S)` then `\s+`: a white-space run; if a non-space follows, leave its last
  // character for the next piece unless the run has only one.
  size_t e = i;
  while (e < n && cls(e) == unicode::kSpace) ++e;
  if (e == n || e - i == 1) return e - i;
  return e - i - 1;
}

// ---- a small JSON reader for encoder.json: one flat object of string -> integer ----------

class FlatJsonReader {
 public:
  FlatJsonReader(std::string_view text, std::string name) : s_(text), name_(std::move(name)) {}

  template <typename F>
  void for_each_entry(F&& f) {
    skip_ws();
    expect('{');
    skip_ws();
    if (peek() == '}') return;
    std::string key;
    while (true) {
      skip_ws();
      read_string(key);
      skip_ws();
      expect(':');
      skip_ws();
      const long long value = read_integer();
      f(key, value);
      skip_ws();
      const char c = next();
      if (c == '}') break;
      if (c != ',') fail("expected ',' or '}'");
    }
  }

 private:
  [[noreturn]] void fail(const std::string& what) const {
    throw std::runtime_error(name_ + ": invalid JSON at byte " + std::to_string(pos_) + ": " +
                             what);
  }
  char peek() const { return pos_ < s_.size() ? s_[pos_] : '\0'; }
  char next() {
    if (pos_ >= s_.size()) fail("unexpected end of file");
    return s_[pos_++];
  }
  void expect(char c) {
    if (next() != c) fail(std::string("expected '") + c + "'");
  }
  void skip_ws() {
    while (pos_ < s_.size() &&
           (s_[pos_] == ' ' || s_[pos_] == '\n' || s_[pos_] == '\r' || s_[pos_] == '\t'))
      ++pos_;
  }
  uint32_t hex4() {
    uint32_t v = 0;
    for (int k = 0; k < 4; ++k) {
      const char c = next();
      v <<= 4;
      if (c >= '0' && c <= '9')
        v |= c - '0';
      else if (c >= 'a' && c <= 'f')
        v |= c - 'a' + 10;
      else if (c >= 'A' && c <= 'F')
        v |= c - 'A' + 10;
      else
        fail("bad \\u escape");
    }
    return v;
  }
  static void append_utf8(std::string& out, uint32_t cp) {
    if (cp < 0x80) {
      out += static_cast<char>(cp);
    } else if (cp < 0x800) {
      out += static_cast<char>(0xC0 | (cp >> 6));
      out += static_cast<char>(0x80 | (cp & 0x3F));
    } else if (cp < 0x10000) {
      out += static_cast<char>(0xE0 | (cp >> 12));
      out += static_cast<char>(0x80 | ((cp >> 6) & 0x3F));
      out += static_cast<char>(0x80 | (cp & 0x3F));
    } else {
      out += static_cast<char>(0xF0 | (cp >> 18));
      out += static_cast<char>(0x80 | ((cp >> 12) & 0x3F));
      out += static_cast<char>(0x80 | ((cp >> 6) & 0x3F));
      out += static_cast<char>(0x80 | (cp & 0x3F));
    }
  }
  void read_string(std::string& out) {
    out.clear();
    expect('"');
    while (true) {
      const char c = next();
      if (c == '"') return;
      if (c != '\\') {
        out += c;
        continue;
      }
      const char e = next();
      switch (e) {
        case '"':
          out += '"';
          break;
        case '\\':
          out += '\\';
          break;
        case '/':
          out += '/';
          break;
        case 'b':
          out += '\b';
          break;
        case 'f':
          out += '\f';
          break;
        case 'n':
          out += '\n';
          break;
        case 'r':
          out += '\r';
          break;
        case 't':
          out += '\t';
          break;
        case 'u': {
          uint32_t cp = hex4();
          if (cp >= 0xD800 && cp <= 0xDBFF) {
            expect('\\');
            expect('u');
            const uint32_t lo = hex4();
            if (lo < 0xDC00 || lo > 0xDFFF) fail("unpaired surrogate");
            cp = 0x10000 + ((cp - 0xD800) << 10) + (lo - 0xDC00);
          }
          append_utf8(out, cp);
          break;
        }
        default:
          fail("bad escape");
      }
    }
  }
  long long read_integer() {
    bool neg = false;
    if (peek() == '-') neg = true, ++pos_;
    if (peek() < '0' || peek() > '9') fail("expected an integer");
    long long v = 0;
    while (peek() >= '0' && peek() <= '9') {
      v = v * 10 + (next() - '0');
      if (v > std::numeric_limits<int32_t>::max()) fail("integer out of range");
    }
    return neg ? -v : v;
  }

  std::string_view s_;
  std::string name_;
  size_t pos_ = 0;
};

std::string read_file(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error("cannot open " + path.string());
  in.seekg(0, std::ios::end);
  const auto size = static_cast<size_t>(in.tellg());
  in.seekg(0);
  std::string data(size, '\0');
  in.read(data.data(), static_cast<std::streamsize>(size));
  if (!in) throw std::runtime_error("cannot read " + path.string());
  return data;
}

std::array<uint32_t, 256> make_byte_to_code_point() {
  std::array<uint32_t, 256> table{};
  uint32_t next = 256;
  for (int b = 0; b < 256; ++b) {
    const bool printable = (b >= 33 && b <= 126) || (b >= 161 && b <= 172) || (b >= 174);
    table[b] = printable ? static_cast<uint32_t>(b) : next++;
  }
  return table;
}

const std::array<uint32_t, 256>& byte_to_code_point_table() {
  static const std::array<uint32_t, 256> table = make_byte_to_code_point();
  return table;
}

uint64_t pair_key(int32_t a, int32_t b) {
  return (static_cast<uint64_t>(static_cast<uint32_t>(a)) << 32) | static_cast<uint32_t>(b);
}

}  // namespace

uint32_t gpt2_byte_to_code_point(uint8_t byte) {
  return byte_to_code_point_table()[byte];
}

std::string utf8_sanitize(std::string_view bytes) {
  std::string out;
  out.reserve(bytes.size());
  size_t i = 0;
  while (i < bytes.size()) {
    const Utf8Step st = utf8_step(bytes, i);
    if (st.ok)
      out.append(bytes.substr(i, st.len));
    else
      out += "\xEF\xBF\xBD";
    i += st.len;
  }
  return out;
}

std::vector<std::string_view> gpt2_pretokenize(std::string_view text) {
  CodePoints c;
  decode_code_points(text, c);
  std::vector<std::string_view> pieces;
  size_t i = 0;
  while (i < c.cp.size()) {
    const size_t len = match_length(c, i);
    pieces.push_back(text.substr(c.offset[i], c.offset[i + len] - c.offset[i]));
    i += len;
  }
  return pieces;
}

struct BpeTokenizer::Impl {
  std::vector<std::string> token_strings;  // id -> string as in encoder.json
  std::vector<std::string> token_bytes;    // id -> raw bytes
  std::unordered_map<std::string, int32_t> ids;
  std::array<int32_t, 256> byte_id{};  // id of the one-symbol token of each byte
  struct Merge {
    int32_t rank;
    int32_t merged;
  };
  std::unordered_map<uint64_t, Merge> merges;
  int32_t num_merges = 0;

  void bpe_append(std::string_view piece, std::vector<int32_t>& out) const;
};

void BpeTokenizer::Impl::bpe_append(std::string_view piece, std::vector<int32_t>& out) const {
  std::vector<int32_t> word(piece.size());
  for (size_t k = 0; k < piece.size(); ++k) word[k] = byte_id[static_cast<uint8_t>(piece[k])];
  while (word.size() > 1) {
    // The lowest-ranked adjacent pair.
    int32_t best_rank = std::numeric_limits<int32_t>::max();
    int32_t a = -1, b = -1, merged = -1;
    for (size_t k = 0; k + 1 < word.size(); ++k) {
      const auto it = merges.find(pair_key(word[k], word[k + 1]));
      if (it != merges.end() && it->second.rank < best_rank) {
        best_rank = it->second.rank, a = word[k], b = word[k + 1], merged = it->second.merged;
      }
    }
    if (merged < 0) break;
    // Replace every non-overlapping occurrence, left to right.
    size_t w = 0;
    for (size_t k = 0; k < word.size();) {
      if (k + 1 < word.size() && word[k] == a && word[k + 1] == b) {
        word[w++] = merged;
        k += 2;
      } else {
        word[w++] = word[k++];
      }
    }
    word.resize(w);
  }
  out.insert(out.end(), word.begin(), word.end());
}

BpeTokenizer::BpeTokenizer(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
BpeTokenizer::BpeTokenizer(BpeTokenizer&&) noexcept = default;
BpeTokenizer& BpeTokenizer::operator=(BpeTokenizer&&) noexcept = default;
BpeTokenizer::~BpeTokenizer() = default;

std::filesystem::path BpeTokenizer::default_dir() {
  return VLMHRL_GPT2_ASSETS;
}

BpeTokenizer BpeTokenizer::from_dir(const std::filesystem::path& dir) {
  return from_files(dir / "encoder.json", dir / "vocab.bpe");
}

BpeTokenizer BpeTokenizer::from_files(const std::filesystem::path& encoder_json,
                                      const std::filesystem::path& vocab_bpe) {
  auto impl = std::make_unique<Impl>();
  const auto& b2u = byte_to_code_point_table();
  std::array<int32_t, 512> u2b;  // code point (< 512) -> byte, or -1
  u2b.fill(-1);
  for (int b = 0; b < 256; ++b) u2b[b2u[b]] = b;

  // encoder.json: token string -> id, ids dense in [0, n).
  {
    const std::string text = read_file(encoder_json);
    const std::string name = encoder_json.string();
    std::vector<std::pair<std::string, int32_t>> entries;
    entries.reserve(50257);
    FlatJsonReader(text, name).for_each_entry([&](const std::string& key, long long value) {
      if (value < 0) throw std::runtime_error(name + ": negative id for \"" + key + "\"");
      entries.emplace_back(key, static_cast<int32_t>(value));
    });
    impl->token_strings.assign(entries.size(), std::string());
    impl->token_bytes.assign(entries.size(), std::string());
    std::vector<bool> seen(entries.size(), false);
    impl->ids.reserve(entries.size() * 2);
    for (auto& [key, id] : entries) {
      if (static_cast<size_t>(id) >= entries.size() || seen[id])
        throw std::runtime_error(name + ": ids are not 0.." + std::to_string(entries.size() - 1) +
                                 " each once (id " + std::to_string(id) + " for \"" + key + "\")");
      seen[id] = true;
      // Token bytes: each code point of the key maps back through bytes_to_unicode. The
      // special token "<|endoftext|>" is plain ASCII and maps to itself.
      std::string bytes;
      for (size_t i = 0; i < key.size();) {
        const Utf8Step st = utf8_step(key, i);
        if (!st.ok || st.cp >= 512 || u2b[st.cp] < 0)
          throw std::runtime_error(name + ": token \"" + key + "\" (id " + std::to_string(id) +
                                   ") has a character outside the byte alphabet");
        bytes += static_cast<char>(u2b[st.cp]);
        i += st.len;
      }
      impl->token_bytes[id] = std::move(bytes);
      if (!impl->ids.emplace(key, id).second)
        throw std::runtime_error(name + ": duplicate token \"" + key + "\"");
      impl->token_strings[id] = std::move(key);
    }
    for (int b = 0; b < 256; ++b) {
      std::string sym;
      const uint32_t cp = b2u[b];
      if (cp < 0x80) {
        sym += static_cast<char>(cp);
      } else {
        sym += static_cast<char>(0xC0 | (cp >> 6));
        sym += static_cast<char>(0x80 | (cp & 0x3F));
      }
      const auto it = impl->ids.find(sym);
      if (it == impl->ids.end())
        throw std::runtime_error(name + ": no token for byte " + std::to_string(b));
      impl->byte_id[b] = it->second;
    }
  }

  // vocab.bpe: "#version" line, then one merge "A B" per line; rank = line index.
  {
    const std::string text = read_file(vocab_bpe);
    const std::string name = vocab_bpe.string();
    size_t pos = 0, line_no = 0;
    int32_t rank = 0;
    impl->merges.reserve(100000);
    std::string joined;
    while (pos < text.size()) {
      size_t eol = text.find('\n', pos);
      if (eol == std::string::npos) eol = text.size();
      std::string_view line(text.data() + pos, eol - pos);
      pos = eol + 1;
      ++line_no;
      if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
      if (line_no == 1 && line.starts_with("#version")) continue;
      if (line.empty()) continue;
      const size_t sp = line.find(' ');
      if (sp == std::string_view::npos || sp == 0 || sp + 1 == line.size() ||
          line.find(' ', sp + 1) != std::string_view::npos)
        throw std::runtime_error(name + ":" + std::to_string(line_no) +
                                 ": expected two symbols separated by one space");
      const std::string_view left = line.substr(0, sp), right = line.substr(sp + 1);
      const auto find = [&](std::string_view s) {
        joined.assign(s);
        const auto it = impl->ids.find(joined);
        if (it == impl->ids.end())
          throw std::runtime_error(name + ":" + std::to_string(line_no) + ": \"" + joined +
                                   "\" is not in " + encoder_json.string());
        return it->second;
      };
      const int32_t a = find(left), b = find(right);
      std::string both(left);
      both += right;
      const int32_t m = find(both);
      impl->merges.emplace(pair_key(a, b), Impl::Merge{rank, m});  // first (lowest) rank wins
      ++rank;
    }
    impl->num_merges = rank;
  }
  return BpeTokenizer(std::move(impl));
}

std::vector<int32_t> BpeTokenizer::encode(std::string_view text) const {
  std::vector<int32_t> out;
  encode_append(text, out);
  return out;
}

void BpeTokenizer::encode_append(std::string_view text, std::vector<int32_t>& out) const {
  for (const std::string_view piece : gpt2_pretokenize(text)) impl_->bpe_append(piece, out);
}

std::string BpeTokenizer::decode_bytes(std::span<const int32_t> ids) const {
  std::string out;
  for (const int32_t id : ids) {
    if (id < 0 || id >= vocab_size())
      throw std::invalid_argument("token id " + std::to_string(id) +
                                  " is outside the vocabulary [0, " + std::to_string(vocab_size()) +
                                  ")");
    out += impl_->token_bytes[id];
  }
  return out;
}

std::string BpeTokenizer::decode(std::span<const int32_t> ids) const {
  return utf8_sanitize(decode_bytes(ids));
}

int32_t BpeTokenizer::vocab_size() const {
  return static_cast<int32_t>(impl_->token_strings.size());
}

const std::string& BpeTokenizer::token_string(int32_t id) const {
  if (id < 0 || id >= vocab_size())
    throw std::invalid_argument("token id " + std::to_string(id) + " is outside the vocabulary");
  return impl_->token_strings[id];
}

int32_t BpeTokenizer::token_id(std::string_view token_string) const {
  const auto it = impl_->ids.find(std::string(token_string));
  return it == impl_->ids.end() ? -1 : it->second;
}

int32_t BpeTokenizer::num_merges() const {
  return impl_->num_merges;
}

}  // namespace vlmhrl::model
