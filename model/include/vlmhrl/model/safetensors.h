// safetensors checkpoints (docs/design/gpt2.md §4.4): reading (F32, F16, BF16 and F64 converted to
// float32; integer dtypes widened to int64), validation, and atomic writing. Every checkpoint
// of the project uses this format, with the model's config as JSON in `__metadata__`.
#pragma once

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace vlmhrl::model {

class ParamStore;

enum class Dtype {
  kBool,
  kU8,
  kI8,
  kU16,
  kI16,
  kF16,
  kBF16,
  kU32,
  kI32,
  kF32,
  kU64,
  kI64,
  kF64,
  kF8E4M3,
  kF8E5M2
};

// "F32", "BF16", ... as written in the header.
std::string_view dtype_name(Dtype dtype);
// Bytes per element.
size_t dtype_size(Dtype dtype);
// Throws std::runtime_error for an unknown name.
Dtype parse_dtype(std::string_view name);
bool dtype_is_float(Dtype dtype);    // F16, BF16, F32, F64 (F8 types are not converted)
bool dtype_is_integer(Dtype dtype);  // BOOL, U8..U64, I8..I64

// IEEE-754 conversions used when reading.
float f16_to_f32(uint16_t bits);
float bf16_to_f32(uint16_t bits);
// Round to nearest even; used by the writer and by tests.
uint16_t f32_to_f16(float value);
uint16_t f32_to_bf16(float value);

struct TensorEntry {
  std::string name;
  Dtype dtype = Dtype::kF32;
  std::vector<int64_t> shape;   // [] is a scalar of one element
  uint64_t begin = 0, end = 0;  // byte offsets into the data buffer
  int64_t numel() const;
  std::string shape_str() const;  // "[768,2304]"
};

// A validated, memory-mapped safetensors file. open() rejects: files shorter than their
// header, header lengths over 100 MB or past the end of the file, headers that do not start
// with '{' or are not valid JSON, unknown dtypes, negative or non-integer shapes, offsets out
// of range, sizes that disagree with shape x dtype, overlapping tensors, holes between them,
// and data after the last tensor. Messages name the file and the tensor.
class SafetensorsFile {
 public:
  static SafetensorsFile open(const std::filesystem::path& path);
  SafetensorsFile(SafetensorsFile&&) noexcept;
  SafetensorsFile& operator=(SafetensorsFile&&) noexcept;
  ~SafetensorsFile();

  const std::filesystem::path& path() const;
  // `__metadata__` (string -> string), empty when absent.
  const std::map<std::string, std::string>& metadata() const;
  // Tensors sorted by name (the `__metadata__` key is not a tensor).
  const std::vector<TensorEntry>& tensors() const;
  const TensorEntry* find(std::string_view name) const;
  const TensorEntry& at(std::string_view name) const;  // throws naming the tensor

  // Raw little-endian bytes of a tensor.
  std::span<const std::byte> bytes(const TensorEntry& entry) const;
  // Float tensors (F32, F16, BF16, F64) as float32; out.size() must equal numel.
  void read_f32(const TensorEntry& entry, std::span<float> out) const;
  std::vector<float> read_f32(std::string_view name) const;
  // Integer tensors (I64, I32, U8 and the other integer dtypes, BOOL) as int64.
  std::vector<int64_t> read_i64(std::string_view name) const;

 private:
  struct Impl;
  explicit SafetensorsFile(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

// Builds a safetensors file in memory and writes it atomically (a temporary file in the same
// folder, flushed, then renamed over the target). Tensors are laid out in the order added;
// the header is padded with spaces to a multiple of 8 bytes so data stays aligned.
class SafetensorsWriter {
 public:
  void set_metadata(std::string key, std::string value);
  // Copies the data. Throws if the name is taken or the element count disagrees with shape.
  void add_f32(std::string name, std::vector<int64_t> shape, std::span<const float> data);
  // F16 or BF16 (rounded from float32), for tests of the reader and compact files.
  void add_f32_as(std::string name, Dtype dtype, std::vector<int64_t> shape,
                  std::span<const float> data);
  void add_i64(std::string name, std::vector<int64_t> shape, std::span<const int64_t> data);
  void add_i32(std::string name, std::vector<int64_t> shape, std::span<const int32_t> data);
  void add_u8(std::string name, std::vector<int64_t> shape, std::span<const uint8_t> data);
  // Any dtype; bytes must hold numel x dtype_size bytes, little-endian.
  void add_raw(std::string name, Dtype dtype, std::vector<int64_t> shape,
               std::span<const std::byte> bytes);

  // The complete file contents.
  std::string serialize() const;
  void write(const std::filesystem::path& path) const;

 private:
  struct Pending {
    std::string name;
    Dtype dtype;
    std::vector<int64_t> shape;
    std::string bytes;
  };
  std::map<std::string, std::string> metadata_;
  std::vector<Pending> tensors_;
};

// Checkpoints of a ParamStore: every parameter by name, F32, plus metadata.
void save_params(const std::filesystem::path& path, ParamStore& params,
                 const std::map<std::string, std::string>& metadata = {});

struct LoadParamsOptions {
  bool allow_missing = false;     // parameters absent from the file keep their values
  bool allow_unexpected = false;  // tensors in the file with no parameter are ignored
};
struct LoadParamsReport {
  std::vector<std::string> loaded, missing, unexpected;
};
// Loads by name, checking shapes (and that dtypes are float). Throws naming the tensor.
LoadParamsReport load_params(const SafetensorsFile& file, ParamStore& params,
                             const LoadParamsOptions& options = {});

}  // namespace vlmhrl::model
