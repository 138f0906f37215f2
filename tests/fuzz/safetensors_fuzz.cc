// The safetensors reader: any file either opens and every tensor reads back, or is refused
// with an exception. The reader maps files, so each input is written to a temporary file.
#include <unistd.h>

#include <cstring>
#include <exception>
#include <filesystem>
#include <fstream>
#include <string>

#include "fuzz_target.h"
#include "vlmhrl/model/safetensors.h"

namespace vlmhrl::fuzz {
namespace {

const std::filesystem::path& scratch_file() {
  static const std::filesystem::path p =
      std::filesystem::temp_directory_path() /
      ("vlmhrl-fuzz-" + std::to_string(getpid()) + ".safetensors");
  return p;
}

// A file of one header (`json`, padded with spaces to a multiple of 8) and `payload`.
std::string file(const std::string& json, const std::string& payload) {
  std::string header = json;
  while (header.size() % 8 != 0) header.push_back(' ');
  std::string out(8, '\0');
  std::uint64_t n = header.size();
  std::memcpy(out.data(), &n, 8);
  return out + header + payload;
}

}  // namespace

void FuzzOne(const std::uint8_t* data, std::size_t size) {
  {
    std::ofstream f(scratch_file(), std::ios::binary | std::ios::trunc);
    f.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  }
  try {
    const model::SafetensorsFile st = model::SafetensorsFile::open(scratch_file());
    (void)st.metadata();
    for (const model::TensorEntry& t : st.tensors()) {
      if (model::dtype_is_float(t.dtype)) {
        (void)st.read_f32(t.name);
      } else if (model::dtype_is_integer(t.dtype)) {
        (void)st.read_i64(t.name);
      }
      (void)st.bytes(t);
    }
  } catch (const std::exception&) {
    // refused with a message
  }
}

std::vector<std::string> Seeds() {
  std::string f32(8, '\0'), f16(4, '\0');
  const float v[2] = {1.5f, -2.0f};
  std::memcpy(f32.data(), v, 8);
  return {file(R"({"w":{"dtype":"F32","shape":[2],"data_offsets":[0,8]}})", f32),
          file(R"({"__metadata__":{"origin":"seed"},"a":{"dtype":"F16","shape":[1,2],)"
               R"("data_offsets":[0,4]},"b":{"dtype":"I64","shape":[],"data_offsets":[4,12]}})",
               f16 + std::string(8, '\1'))};
}

}  // namespace vlmhrl::fuzz
