// Replays a harness's seeds and every file of the given corpus folders through FuzzOne, so
// the committed corpora are rerun by CTest without clang.
//   fuzz_replay_X [--write-seeds DIR] [CORPUS_DIR...]
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "fuzz_target.h"

namespace {

void run(const std::string& bytes) {
  vlmhrl::fuzz::FuzzOne(reinterpret_cast<const std::uint8_t*>(bytes.data()), bytes.size());
}

}  // namespace

int main(int argc, char** argv) {
  namespace fs = std::filesystem;
  std::size_t inputs = 0;
  for (const std::string& s : vlmhrl::fuzz::Seeds()) {
    run(s);
    ++inputs;
  }
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "--write-seeds" && i + 1 < argc) {
      const fs::path dir = argv[++i];
      fs::create_directories(dir);
      int k = 0;
      for (const std::string& s : vlmhrl::fuzz::Seeds()) {
        std::ofstream(dir / ("seed-" + std::to_string(k++)), std::ios::binary) << s;
      }
      continue;
    }
    if (!fs::is_directory(arg)) {
      std::fprintf(stderr, "%s: no corpus folder %s\n", argv[0], arg.c_str());
      return 2;
    }
    for (const auto& e : fs::recursive_directory_iterator(arg)) {
      if (!e.is_regular_file()) continue;
      std::ifstream in(e.path(), std::ios::binary);
      std::ostringstream bytes;
      bytes << in.rdbuf();
      run(bytes.str());
      ++inputs;
    }
  }
  std::printf("%s: %zu inputs replayed\n", argv[0], inputs);
  return 0;
}
