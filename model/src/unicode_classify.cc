#include <algorithm>

#include "unicode_tables.h"

namespace vlmhrl::model::unicode {

CodePointClass classify(uint32_t cp) {
  if (cp < 0x80) {
    if ((cp >= 'a' && cp <= 'z') || (cp >= 'A' && cp <= 'Z')) return kLetter;
    if (cp >= '0' && cp <= '9') return kNumber;
    if (cp == ' ' || (cp >= 0x09 && cp <= 0x0D)) return kSpace;
    return kOther;
  }
  const CodePointRange* end = kCodePointRanges + kNumCodePointRanges;
  const CodePointRange* it = std::upper_bound(
      kCodePointRanges, end, cp, [](uint32_t v, const CodePointRange& r) { return v < r.first; });
  if (it == kCodePointRanges) return kOther;
  --it;
  return cp <= it->last ? static_cast<CodePointClass>(it->cls) : kOther;
}

}  // namespace vlmhrl::model::unicode
