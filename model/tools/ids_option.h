// Parsing of "464,2068 ..." id lists for the tools.
#pragma once

#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

namespace vlmhrl::model::tools {

// Ids separated by commas and/or white space; throws std::invalid_argument on anything else.
inline std::vector<int32_t> parse_ids(const std::string& text) {
  std::vector<int32_t> ids;
  size_t i = 0;
  while (i < text.size()) {
    const char c = text[i];
    if (c == ',' || c == ' ' || c == '\t' || c == '\n') {
      ++i;
      continue;
    }
    size_t end = i;
    while (end < text.size() && ((text[end] >= '0' && text[end] <= '9') || text[end] == '-')) ++end;
    if (end == i)
      throw std::invalid_argument("--ids: unexpected character '" + std::string(1, c) + "'");
    const std::string tok = text.substr(i, end - i);
    try {
      size_t used = 0;
      const long v = std::stol(tok, &used);
      if (used != tok.size() || v < INT32_MIN || v > INT32_MAX) throw std::out_of_range(tok);
      ids.push_back(static_cast<int32_t>(v));
    } catch (const std::exception&) {
      throw std::invalid_argument("--ids: \"" + tok + "\" is not an integer");
    }
    i = end;
  }
  return ids;
}

}  // namespace vlmhrl::model::tools
