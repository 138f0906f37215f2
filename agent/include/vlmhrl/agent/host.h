// The host a figure was measured on: hosts vary (Zen 2 with AVX2 only, Zen 5 with AVX-512),
// so every run record and benchmark names its CPU.
#pragma once

#include <string>

namespace vlmhrl::agent {

// The CPU's model name and the vector units that decide the engine's kernels, e.g.
// "AMD EPYC 9B45 (AVX-512)" (some hosts report only "AMD EPYC").
std::string cpu_model();

}  // namespace vlmhrl::agent
