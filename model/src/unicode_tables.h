// Code-point classes used by the GPT-2 pre-tokeniser (\p{L}, \p{N}, \s).
#pragma once

#include <cstdint>

namespace vlmhrl::model::unicode {

enum CodePointClass : uint8_t { kOther = 0, kLetter = 1, kNumber = 2, kSpace = 4 };

struct CodePointRange {
  uint32_t first;
  uint32_t last;  // inclusive
  uint8_t cls;
};

// Generated table (unicode_tables.cc): sorted, disjoint, classes other than kOther only.
extern const CodePointRange kCodePointRanges[];
extern const int kNumCodePointRanges;

// Class of one code point: ASCII by a small table, everything else by binary search.
CodePointClass classify(uint32_t cp);

}  // namespace vlmhrl::model::unicode
