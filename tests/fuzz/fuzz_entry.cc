// libFuzzer's entry point over the harness's FuzzOne (built only with clang, scripts/fuzz.sh).
#include "fuzz_target.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  vlmhrl::fuzz::FuzzOne(data, size);
  return 0;
}
