#include "vlmhrl/model/bpe_tokenizer.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace vlmhrl::model {
namespace {

const BpeTokenizer& tokenizer() {
  static const BpeTokenizer tok = BpeTokenizer::from_default_dir();
  return tok;
}

std::vector<int32_t> ids(std::initializer_list<int32_t> v) {
  return v;
}

TEST(BpeTokenizer, LoadsTheShippedVocabulary) {
  EXPECT_EQ(tokenizer().vocab_size(), 50257);
  EXPECT_EQ(tokenizer().num_merges(), 50000);
  EXPECT_EQ(tokenizer().token_id("<|endoftext|>"), BpeTokenizer::kEndOfText);
  EXPECT_EQ(tokenizer().token_string(9060), "image");
  EXPECT_EQ(tokenizer().token_string(2939), "\xC4\xA0image");  // "Ġimage"
  EXPECT_EQ(tokenizer().token_id("nonexistent-token-string"), -1);
}

TEST(BpeTokenizer, ByteAlphabet) {
  EXPECT_EQ(gpt2_byte_to_code_point(' '), 0x120u);
  EXPECT_EQ(gpt2_byte_to_code_point('\n'), 0x10Au);
  EXPECT_EQ(gpt2_byte_to_code_point(0x7F), 0x121u);
  EXPECT_EQ(gpt2_byte_to_code_point(0xAD), 0x143u);
  EXPECT_EQ(gpt2_byte_to_code_point('A'), static_cast<uint32_t>('A'));
  EXPECT_EQ(gpt2_byte_to_code_point(0xFF), 0xFFu);
  EXPECT_EQ(gpt2_byte_to_code_point(0x00), 256u);
}

// Every test vector of docs/design/gpt2.md §4.6.
TEST(BpeTokenizer, SpecVectors) {
  const BpeTokenizer& t = tokenizer();
  EXPECT_EQ(t.encode("Hello world"), ids({15496, 995}));
  EXPECT_EQ(t.encode("it's  2 spaces   end"), ids({270, 338, 220, 362, 9029, 220, 220, 886}));
  EXPECT_EQ(t.encode("na\xC3\xAFve caf\xC3\xA9 \xF0\x9F\x98\x80"),
            ids({2616, 38776, 40304, 30325, 222}));
  EXPECT_EQ(t.encode("a\n\n b"), ids({64, 628, 275}));
  EXPECT_EQ(t.encode("Hello World!!  \n"), ids({15496, 2159, 3228, 220, 220, 198}));
  EXPECT_EQ(t.encode("I'M DON'T don't"), ids({40, 6, 44, 23917, 6, 51, 836, 470}));
  EXPECT_EQ(t.encode("  leading"), ids({220, 3756}));
  EXPECT_EQ(t.encode("trailing  "), ids({9535, 4386, 220, 220}));
  EXPECT_EQ(t.encode("[prior knowledge: ]"), ids({58, 3448, 273, 3725, 25, 2361}));
  EXPECT_EQ(t.encode("go to the red ball!"), ids({2188, 284, 262, 2266, 2613, 0}));
  EXPECT_EQ(t.encode("open the blue door!"), ids({9654, 262, 4171, 3420, 0}));
  EXPECT_EQ(t.encode("pass the yellow door!"), ids({6603, 262, 7872, 3420, 0}));
  EXPECT_EQ(t.encode("drop next to the grey key!"), ids({14781, 1306, 284, 262, 13791, 1994, 0}));
  EXPECT_EQ(t.encode("|image|"), ids({91, 9060, 91}));
  EXPECT_EQ(t.encode("|imageimage|"), ids({91, 9060, 9060, 91}));
  EXPECT_EQ(t.encode("|imageimageimage|"), ids({91, 9060, 9060, 9060, 91}));
  EXPECT_EQ(t.encode("[start]"), ids({58, 9688, 60}));
  EXPECT_EQ(t.encode("[Start]"), ids({58, 10434, 60}));
  EXPECT_EQ(t.encode("[InProgress]"), ids({58, 818, 32577, 60}));
  EXPECT_EQ(t.encode("[Success]"), ids({58, 33244, 60}));
  EXPECT_EQ(t.encode("[Failure]"), ids({58, 50015, 60}));
  EXPECT_EQ(t.encode(" image"), ids({2939}));
  EXPECT_EQ(t.encode("|image|").size(), 3u);
}

// The worked example of docs/design/high-level-policy.md §6.3: the author-style prefix.
TEST(BpeTokenizer, HistoryPrefixExample) {
  EXPECT_EQ(tokenizer().encode("[prior knowledge: ]Mission: pick up the red ball|image|[start]"),
            ids({58, 3448, 273, 3725, 25, 2361, 37057, 25, 2298, 510, 262, 2266, 2613, 91, 9060, 91,
                 58, 9688, 60}));
}

TEST(BpeTokenizer, EmptyText) {
  EXPECT_TRUE(tokenizer().encode("").empty());
  EXPECT_TRUE(gpt2_pretokenize("").empty());
  EXPECT_EQ(tokenizer().decode(std::vector<int32_t>{}), "");
}

std::vector<std::string> pieces(std::string_view text) {
  std::vector<std::string> out;
  for (auto p : gpt2_pretokenize(text)) out.emplace_back(p);
  return out;
}

using Pieces = std::vector<std::string>;

TEST(Gpt2Pretokenize, RegexSemantics) {
  // Contractions are case-sensitive and only after the ASCII apostrophe.
  EXPECT_EQ(pieces("we'll they've you're he'd I'm"),
            (Pieces{"we", "'ll", " they", "'ve", " you", "'re", " he", "'d", " I", "'m"}));
  EXPECT_EQ(pieces("DON'T"), (Pieces{"DON", "'", "T"}));
  EXPECT_EQ(pieces("'x"), (Pieces{"'", "x"}));
  EXPECT_EQ(pieces("!'s"), (Pieces{"!'", "s"}));
  // A space run before a word leaves its last space to the word.
  EXPECT_EQ(pieces("a   b"), (Pieces{"a", "  ", " b"}));
  // ... but a single non-space white-space character stays on its own.
  EXPECT_EQ(pieces("a\nb"), (Pieces{"a", "\n", "b"}));
  EXPECT_EQ(pieces("a\n\nb"), (Pieces{"a", "\n", "\n", "b"}));
  EXPECT_EQ(pieces("a \n b"), (Pieces{"a", " \n", " b"}));
  // Trailing white space is one piece.
  EXPECT_EQ(pieces("x \t\n"), (Pieces{"x", " \t\n"}));
  // Numbers and letters are separate runs; the optional prefix is only the ASCII space.
  EXPECT_EQ(pieces("abc123 45x"), (Pieces{"abc", "123", " 45", "x"}));
  EXPECT_EQ(pieces("\tword"), (Pieces{"\t", "word"}));
  EXPECT_EQ(pieces(" ...!"), (Pieces{" ...!"}));
  // Non-ASCII classes: letters (CJK, Cyrillic), numbers (superscript two, roman numeral
  // twelve), white space (no-break space, ideographic space).
  EXPECT_EQ(pieces("\xE6\x9D\xB1\xE4\xBA\xAC \xD0\x9F\xD1\x80"),
            (Pieces{"\xE6\x9D\xB1\xE4\xBA\xAC", " \xD0\x9F\xD1\x80"}));
  EXPECT_EQ(pieces("x\xC2\xB2\xE2\x85\xAB"), (Pieces{"x", "\xC2\xB2\xE2\x85\xAB"}));
  EXPECT_EQ(pieces("a\xC2\xA0\xC2\xA0"
                   "b"),
            (Pieces{"a", "\xC2\xA0", "\xC2\xA0", "b"}));
  EXPECT_EQ(pieces("a\xE3\x80\x80 b"), (Pieces{"a", "\xE3\x80\x80", " b"}));
  // Combining marks (Mn) are neither letters nor numbers: Devanagari "namaste".
  EXPECT_EQ(
      pieces("\xE0\xA4\xA8\xE0\xA4\xAE\xE0\xA4\xB8\xE0\xA5\x8D\xE0\xA4\xA4\xE0\xA5\x87").size(),
      4u);
}

TEST(Gpt2Pretokenize, InvalidUtf8IsKeptByteForByte) {
  const std::string text = "ab\xFF\xFE cd\xC3";
  std::string joined;
  for (auto p : gpt2_pretokenize(text)) joined += p;
  EXPECT_EQ(joined, text);
  // Invalid bytes still encode (byte-level BPE covers every byte) and decode back exactly.
  const auto v = tokenizer().encode(text);
  EXPECT_EQ(tokenizer().decode_bytes(v), text);
}

TEST(BpeTokenizer, DecodeRoundTrip) {
  const std::vector<std::string> texts = {
      "Hello world", "it's  2 spaces   end", "na\xC3\xAFve caf\xC3\xA9 \xF0\x9F\x98\x80",
      "a\n\n b\r\n\ttabs", "[prior knowledge: ]Mission: go to the red ball|image|[start]"};
  for (const auto& s : texts) EXPECT_EQ(tokenizer().decode(tokenizer().encode(s)), s) << s;
}

TEST(BpeTokenizer, DecodeReplacesBrokenUtf8) {
  // " 😀" is split over two tokens (30325 = space + first three bytes, 222 = last byte);
  // decoding only the first gives a truncated sequence, which becomes one U+FFFD.
  EXPECT_EQ(tokenizer().decode(ids({30325})), " \xEF\xBF\xBD");
  EXPECT_EQ(tokenizer().decode(ids({30325, 222})), " \xF0\x9F\x98\x80");
  EXPECT_EQ(tokenizer().decode(ids({BpeTokenizer::kEndOfText})), "<|endoftext|>");
  EXPECT_THROW(tokenizer().decode(ids({50257})), std::invalid_argument);
  EXPECT_THROW(tokenizer().decode(ids({-1})), std::invalid_argument);
}

TEST(Utf8Sanitize, MaximalSubparts) {
  EXPECT_EQ(utf8_sanitize("ok"), "ok");
  EXPECT_EQ(utf8_sanitize("\xFF"), "\xEF\xBF\xBD");
  EXPECT_EQ(utf8_sanitize("\xE2\x82"), "\xEF\xBF\xBD");              // truncated 3-byte
  EXPECT_EQ(utf8_sanitize("\xE2\x82x"), "\xEF\xBF\xBDx");            // then ASCII
  EXPECT_EQ(utf8_sanitize("\xC0\xAF"), "\xEF\xBF\xBD\xEF\xBF\xBD");  // overlong
  EXPECT_EQ(utf8_sanitize("\xED\xA0\x80"), "\xEF\xBF\xBD\xEF\xBF\xBD\xEF\xBF\xBD");  // surrogate
}

// 400 random texts (letters, numbers, white space of several kinds, emoji, scripts with
// combining marks) encoded by an independent Python implementation of docs/design/gpt2.md §4.6 on
// the `regex` module; see bpe_reference_vectors_gen.py.
TEST(BpeTokenizer, MatchesReferenceImplementation) {
  std::ifstream in("tests/model/bpe_reference_vectors.json");
  ASSERT_TRUE(in) << "run from the repository root";
  const auto cases = nlohmann::json::parse(in);
  ASSERT_EQ(cases.size(), 400u);
  int mismatches = 0;
  for (const auto& c : cases) {
    const std::string text = c.at("text");
    const auto expected = c.at("ids").get<std::vector<int32_t>>();
    const auto got = tokenizer().encode(text);
    if (got != expected && ++mismatches <= 5) ADD_FAILURE() << "text: " << text;
    EXPECT_EQ(tokenizer().decode(got), text);
  }
  EXPECT_EQ(mismatches, 0);
}

TEST(BpeTokenizer, RejectsBadFiles) {
  const auto dir = std::filesystem::temp_directory_path() / "vlmhrl_bpe_test";
  std::filesystem::create_directories(dir);
  EXPECT_THROW(BpeTokenizer::from_dir(dir / "missing"), std::runtime_error);
  {
    std::ofstream(dir / "encoder.json") << "{\"a\": 0, \"b\": }";
    std::ofstream(dir / "vocab.bpe") << "#version: 0.2\n";
  }
  EXPECT_THROW(BpeTokenizer::from_dir(dir), std::runtime_error);
  {
    std::ofstream(dir / "encoder.json") << "{\"a\": 0, \"b\": 5}";  // ids not dense
  }
  EXPECT_THROW(BpeTokenizer::from_dir(dir), std::runtime_error);
  std::filesystem::remove_all(dir);
}

TEST(BpeTokenizer, ExplicitFilePaths) {
  const auto dir = BpeTokenizer::default_dir();
  const auto t = BpeTokenizer::from_files(dir / "encoder.json", dir / "vocab.bpe");
  EXPECT_EQ(t.encode("Hello world"), ids({15496, 995}));
}

}  // namespace
}  // namespace vlmhrl::model
