// The contract of a fuzz harness here: FuzzOne() must return normally for every input (an
// expected rejection is caught inside); a crash, a sanitizer report, a hang or a broken
// invariant (abort) is a finding. Seeds() are valid inputs the corpus starts from. The same
// harness links into a libFuzzer binary (scripts/fuzz.sh, clang) and into a replay binary
// that runs the seeds and the committed corpus under CTest (any compiler).
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

namespace vlmhrl::fuzz {

void FuzzOne(const std::uint8_t* data, std::size_t size);
std::vector<std::string> Seeds();

// Aborts with `what` when `ok` is false: an invariant the harness checks.
void require(bool ok, const char* what);

}  // namespace vlmhrl::fuzz
