#include <cstdio>
#include <cstdlib>

#include "fuzz_target.h"

namespace vlmhrl::fuzz {

void require(bool ok, const char* what) {
  if (ok) return;
  std::fprintf(stderr, "fuzz invariant broken: %s\n", what);
  std::abort();
}

}  // namespace vlmhrl::fuzz
