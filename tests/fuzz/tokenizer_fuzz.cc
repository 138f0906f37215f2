// The GPT-2 byte-level BPE tokenizer: every byte string encodes, and decoding its tokens gives
// the same bytes back (byte-level BPE loses nothing).
#include <string>
#include <string_view>

#include "fuzz_target.h"
#include "vlmhrl/model/bpe_tokenizer.h"

namespace vlmhrl::fuzz {

void FuzzOne(const std::uint8_t* data, std::size_t size) {
  static const model::BpeTokenizer tokenizer = model::BpeTokenizer::from_default_dir();
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  const std::vector<int32_t> ids = tokenizer.encode(text);
  require(tokenizer.decode_bytes(ids) == text, "decode_bytes(encode(text)) == text");
}

std::vector<std::string> Seeds() {
  return {"open the blue box", " pick up the red ball, then go to the green key.",
          "\xc3\xa9t\xc3\xa9 \xe2\x82\xac 123 's 've \n\t  x", std::string("\xff\xfe\x00 a", 5)};
}

}  // namespace vlmhrl::fuzz
