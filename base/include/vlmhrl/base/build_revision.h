// The git revision this binary was built from (cmake/BuildRevision.cmake): the commit, with
// "-dirty" when tracked files differed from it at build time, or "unknown". What a result
// records as the code that produced it, whatever the checkout says when the binary runs.
#pragma once

namespace vlmhrl::base {

const char* build_revision();

}  // namespace vlmhrl::base
