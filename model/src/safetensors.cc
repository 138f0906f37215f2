#include "vlmhrl/model/safetensors.h"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <bit>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <system_error>

#include "vlmhrl/base/atomic_file.h"

namespace vlmhrl::model {
namespace {

static_assert(std::endian::native == std::endian::little, "safetensors data is little-endian");

constexpr uint64_t kMaxHeaderBytes = 100'000'000;  // the reference implementation's cap

struct DtypeInfo {
  Dtype dtype;
  const char* name;
  size_t size;
};
constexpr DtypeInfo kDtypes[] = {
    {Dtype::kBool, "BOOL", 1}, {Dtype::kU8, "U8", 1},          {Dtype::kI8, "I8", 1},
    {Dtype::kU16, "U16", 2},   {Dtype::kI16, "I16", 2},        {Dtype::kF16, "F16", 2},
    {Dtype::kBF16, "BF16", 2}, {Dtype::kU32, "U32", 4},        {Dtype::kI32, "I32", 4},
    {Dtype::kF32, "F32", 4},   {Dtype::kU64, "U64", 8},        {Dtype::kI64, "I64", 8},
    {Dtype::kF64, "F64", 8},   {Dtype::kF8E4M3, "F8_E4M3", 1}, {Dtype::kF8E5M2, "F8_E5M2", 1},
};

const DtypeInfo& info(Dtype d) {
  for (const auto& i : kDtypes)
    if (i.dtype == d) return i;
  throw std::invalid_argument("unknown dtype enum value");
}

[[noreturn]] void fail(const std::filesystem::path& path, const std::string& what) {
  throw std::runtime_error("safetensors " + path.string() + ": " + what);
}

std::string shape_string(const std::vector<int64_t>& shape) {
  std::string s = "[";
  for (size_t i = 0; i < shape.size(); ++i) {
    if (i) s += ',';
    s += std::to_string(shape[i]);
  }
  s += ']';
  return s;
}

// numel with overflow checks; -1 if it does not fit.
int64_t checked_numel(const std::vector<int64_t>& shape) {
  int64_t n = 1;
  for (const int64_t d : shape) {
    if (d < 0) return -1;
    if (d != 0 && n > std::numeric_limits<int64_t>::max() / d) return -1;
    n *= d;
  }
  return n;
}

template <typename T>
T load_le(const std::byte* p) {
  T v;
  std::memcpy(&v, p, sizeof(T));
  return v;
}

}  // namespace

std::string_view dtype_name(Dtype dtype) {
  return info(dtype).name;
}
size_t dtype_size(Dtype dtype) {
  return info(dtype).size;
}

Dtype parse_dtype(std::string_view name) {
  for (const auto& i : kDtypes)
    if (name == i.name) return i.dtype;
  throw std::runtime_error("unknown safetensors dtype \"" + std::string(name) + "\"");
}

bool dtype_is_float(Dtype d) {
  return d == Dtype::kF16 || d == Dtype::kBF16 || d == Dtype::kF32 || d == Dtype::kF64;
}
bool dtype_is_integer(Dtype d) {
  switch (d) {
    case Dtype::kBool:
    case Dtype::kU8:
    case Dtype::kI8:
    case Dtype::kU16:
    case Dtype::kI16:
    case Dtype::kU32:
    case Dtype::kI32:
    case Dtype::kU64:
    case Dtype::kI64:
      return true;
    default:
      return false;
  }
}

float f16_to_f32(uint16_t h) {
  const uint32_t sign = static_cast<uint32_t>(h & 0x8000u) << 16;
  const uint32_t exp = (h >> 10) & 0x1Fu;
  uint32_t mant = h & 0x3FFu;
  uint32_t bits;
  if (exp == 0) {
    if (mant == 0) {
      bits = sign;  // +-0
    } else {        // subnormal: normalise
      int e = -1;
      do {
        mant <<= 1;
        ++e;
      } while ((mant & 0x400u) == 0);
      bits = sign | (static_cast<uint32_t>(127 - 15 - e) << 23) | ((mant & 0x3FFu) << 13);
    }
  } else if (exp == 0x1F) {
    bits = sign | 0x7F800000u | (mant << 13);  // inf / nan
  } else {
    bits = sign | ((exp + 127 - 15) << 23) | (mant << 13);
  }
  return std::bit_cast<float>(bits);
}

float bf16_to_f32(uint16_t bits) {
  return std::bit_cast<float>(static_cast<uint32_t>(bits) << 16);
}

uint16_t f32_to_bf16(float value) {
  uint32_t x = std::bit_cast<uint32_t>(value);
  if ((x & 0x7FFFFFFFu) > 0x7F800000u) return static_cast<uint16_t>((x >> 16) | 0x40);  // nan
  x += 0x7FFFu + ((x >> 16) & 1u);  // round to nearest even
  return static_cast<uint16_t>(x >> 16);
}

uint16_t f32_to_f16(float value) {
  const uint32_t x = std::bit_cast<uint32_t>(value);
  const uint16_t sign = static_cast<uint16_t>((x >> 16) & 0x8000u);
  const uint32_t ax = x & 0x7FFFFFFFu;
  if (ax > 0x7F800000u) return sign | 0x7E00u;   // nan
  if (ax >= 0x477FF000u) return sign | 0x7C00u;  // rounds to >= 65520: inf
  if (ax < 0x38800000u) {                        // below the smallest normal half: subnormal
    const float a = std::bit_cast<float>(ax);
    // Subnormal halves are multiples of 2^-24; nearbyint rounds half to even.
    return sign | static_cast<uint16_t>(std::nearbyint(a * 16777216.0f));
  }
  uint32_t r = ax + 0xFFFu + ((ax >> 13) & 1u);  // round mantissa to 10 bits, nearest even
  return sign | static_cast<uint16_t>(((r >> 13) - ((127 - 15) << 10)) & 0xFFFFu);
}

int64_t TensorEntry::numel() const {
  return checked_numel(shape);
}
std::string TensorEntry::shape_str() const {
  return shape_string(shape);
}

// ---- reader ---------------------------------------------------------------------------

struct SafetensorsFile::Impl {
  std::filesystem::path path;
  void* map = nullptr;
  size_t map_size = 0;
  const std::byte* data = nullptr;  // start of the data buffer
  uint64_t data_size = 0;
  std::map<std::string, std::string> metadata;
  std::vector<TensorEntry> tensors;

  ~Impl() {
    if (map) munmap(map, map_size);
  }
};

SafetensorsFile::SafetensorsFile(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
SafetensorsFile::SafetensorsFile(SafetensorsFile&&) noexcept = default;
SafetensorsFile& SafetensorsFile::operator=(SafetensorsFile&&) noexcept = default;
SafetensorsFile::~SafetensorsFile() = default;

SafetensorsFile SafetensorsFile::open(const std::filesystem::path& path) {
  auto impl = std::make_unique<Impl>();
  impl->path = path;
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) fail(path, std::string("cannot open: ") + std::strerror(errno));
  struct stat st {};
  if (fstat(fd, &st) != 0) {
    const int err = errno;
    ::close(fd);
    fail(path, std::string("cannot stat: ") + std::strerror(err));
  }
  const auto file_size = static_cast<uint64_t>(st.st_size);
  if (file_size < 8) {
    ::close(fd);
    fail(path, "truncated: " + std::to_string(file_size) +
                   " bytes, shorter than the 8-byte header length");
  }
  impl->map_size = static_cast<size_t>(file_size);
  impl->map = mmap(nullptr, impl->map_size, PROT_READ, MAP_PRIVATE, fd, 0);
  ::close(fd);
  if (impl->map == MAP_FAILED) {
    impl->map = nullptr;
    fail(path, std::string("cannot map: ") + std::strerror(errno));
  }
  const auto* base = static_cast<const std::byte*>(impl->map);
  const uint64_t n = load_le<uint64_t>(base);
  if (n > kMaxHeaderBytes)
    fail(path, "header length " + std::to_string(n) + " exceeds the 100 MB limit");
  if (n > file_size - 8)
    fail(path, "truncated: header length " + std::to_string(n) + " but only " +
                   std::to_string(file_size - 8) + " bytes follow");
  const std::string_view header(reinterpret_cast<const char*>(base + 8), n);
  if (n < 2 || header[0] != '{') fail(path, "header does not start with '{'");
  impl->data = base + 8 + n;
  impl->data_size = file_size - 8 - n;

  nlohmann::json j;
  try {
    j = nlohmann::json::parse(header);
  } catch (const nlohmann::json::exception& e) {
    fail(path, std::string("header is not valid JSON: ") + e.what());
  }
  if (!j.is_object()) fail(path, "header is not a JSON object");
  for (auto it = j.begin(); it != j.end(); ++it) {
    const std::string& name = it.key();
    const auto& v = it.value();
    if (name == "__metadata__") {
      if (!v.is_object()) fail(path, "__metadata__ is not an object");
      for (auto m = v.begin(); m != v.end(); ++m) {
        if (!m.value().is_string())
          fail(path, "__metadata__ value of \"" + m.key() + "\" is not a string");
        impl->metadata[m.key()] = m.value().get<std::string>();
      }
      continue;
    }
    const auto bad = [&](const std::string& what) {
      fail(path, "tensor \"" + name + "\": " + what);
    };
    if (!v.is_object()) bad("entry is not an object");
    TensorEntry e;
    e.name = name;
    const auto dt = v.find("dtype");
    if (dt == v.end() || !dt->is_string()) bad("missing string \"dtype\"");
    try {
      e.dtype = parse_dtype(dt->get<std::string>());
    } catch (const std::runtime_error& ex) {
      bad(ex.what());
    }
    const auto sh = v.find("shape");
    if (sh == v.end() || !sh->is_array()) bad("missing array \"shape\"");
    for (const auto& d : *sh) {
      if (!d.is_number_integer() || d.get<int64_t>() < 0)
        bad("shape entries must be non-negative integers, got " + sh->dump());
      e.shape.push_back(d.get<int64_t>());
    }
    const auto off = v.find("data_offsets");
    if (off == v.end() || !off->is_array() || off->size() != 2 || !(*off)[0].is_number_unsigned() ||
        !(*off)[1].is_number_unsigned())
      bad("\"data_offsets\" must be two non-negative integers");
    e.begin = (*off)[0].get<uint64_t>();
    e.end = (*off)[1].get<uint64_t>();
    if (e.begin > e.end)
      bad("data_offsets [" + std::to_string(e.begin) + "," + std::to_string(e.end) +
          "] end before begin");
    if (e.end > impl->data_size)
      bad("data_offsets [" + std::to_string(e.begin) + "," + std::to_string(e.end) +
          "] past the end of the data buffer (" + std::to_string(impl->data_size) +
          " bytes; truncated file?)");
    const int64_t numel = checked_numel(e.shape);
    if (numel < 0) bad("shape " + e.shape_str() + " is too large");
    const uint64_t want = static_cast<uint64_t>(numel) * dtype_size(e.dtype);
    if (e.end - e.begin != want)
      bad("data_offsets [" + std::to_string(e.begin) + "," + std::to_string(e.end) + "] hold " +
          std::to_string(e.end - e.begin) + " bytes but " + std::string(dtype_name(e.dtype)) +
          e.shape_str() + " needs " + std::to_string(want));
    impl->tensors.push_back(std::move(e));
  }
  // The tensors must tile the data buffer: no overlaps, no holes, nothing after the end.
  std::vector<const TensorEntry*> by_offset;
  for (const auto& e : impl->tensors) by_offset.push_back(&e);
  std::sort(by_offset.begin(), by_offset.end(), [](const TensorEntry* a, const TensorEntry* b) {
    return a->begin != b->begin ? a->begin < b->begin : a->end < b->end;
  });
  uint64_t cursor = 0;
  const TensorEntry* prev = nullptr;
  for (const TensorEntry* e : by_offset) {
    if (e->begin < cursor)
      fail(path, "tensor \"" + e->name + "\" overlaps \"" + prev->name + "\" (starts at " +
                     std::to_string(e->begin) + ", previous ends at " + std::to_string(cursor) +
                     ")");
    if (e->begin > cursor)
      fail(path, "hole in the data buffer: bytes [" + std::to_string(cursor) + "," +
                     std::to_string(e->begin) + ") before tensor \"" + e->name +
                     "\" belong to no tensor");
    cursor = e->end;
    prev = e;
  }
  if (cursor != impl->data_size)
    fail(path, "data buffer has " + std::to_string(impl->data_size) +
                   " bytes but the tensors end at " + std::to_string(cursor));
  std::sort(impl->tensors.begin(), impl->tensors.end(),
            [](const TensorEntry& a, const TensorEntry& b) { return a.name < b.name; });
  return SafetensorsFile(std::move(impl));
}

const std::filesystem::path& SafetensorsFile::path() const {
  return impl_->path;
}
const std::map<std::string, std::string>& SafetensorsFile::metadata() const {
  return impl_->metadata;
}
const std::vector<TensorEntry>& SafetensorsFile::tensors() const {
  return impl_->tensors;
}

const TensorEntry* SafetensorsFile::find(std::string_view name) const {
  const auto& t = impl_->tensors;
  const auto it =
      std::lower_bound(t.begin(), t.end(), name,
                       [](const TensorEntry& e, std::string_view n) { return e.name < n; });
  return it != t.end() && it->name == name ? &*it : nullptr;
}

const TensorEntry& SafetensorsFile::at(std::string_view name) const {
  const TensorEntry* e = find(name);
  if (!e) fail(impl_->path, "no tensor \"" + std::string(name) + "\"");
  return *e;
}

std::span<const std::byte> SafetensorsFile::bytes(const TensorEntry& e) const {
  return {impl_->data + e.begin, static_cast<size_t>(e.end - e.begin)};
}

void SafetensorsFile::read_f32(const TensorEntry& e, std::span<float> out) const {
  if (static_cast<int64_t>(out.size()) != e.numel())
    fail(impl_->path, "tensor \"" + e.name + "\" has " + std::to_string(e.numel()) +
                          " elements, destination has " + std::to_string(out.size()));
  const std::byte* p = impl_->data + e.begin;
  const size_t n = out.size();
  switch (e.dtype) {
    case Dtype::kF32:
      std::memcpy(out.data(), p, n * 4);
      break;
    case Dtype::kF16:
      for (size_t i = 0; i < n; ++i) out[i] = f16_to_f32(load_le<uint16_t>(p + 2 * i));
      break;
    case Dtype::kBF16:
      for (size_t i = 0; i < n; ++i) out[i] = bf16_to_f32(load_le<uint16_t>(p + 2 * i));
      break;
    case Dtype::kF64:
      for (size_t i = 0; i < n; ++i) out[i] = static_cast<float>(load_le<double>(p + 8 * i));
      break;
    default:
      fail(impl_->path, "tensor \"" + e.name + "\" has dtype " + std::string(dtype_name(e.dtype)) +
                            ", expected a float dtype (F32, F16, BF16, F64)");
  }
}

std::vector<float> SafetensorsFile::read_f32(std::string_view name) const {
  const TensorEntry& e = at(name);
  std::vector<float> out(static_cast<size_t>(e.numel()));
  read_f32(e, out);
  return out;
}

std::vector<int64_t> SafetensorsFile::read_i64(std::string_view name) const {
  const TensorEntry& e = at(name);
  const size_t n = static_cast<size_t>(e.numel());
  std::vector<int64_t> out(n);
  const std::byte* p = impl_->data + e.begin;
  for (size_t i = 0; i < n; ++i) {
    switch (e.dtype) {
      case Dtype::kBool:
      case Dtype::kU8:
        out[i] = load_le<uint8_t>(p + i);
        break;
      case Dtype::kI8:
        out[i] = load_le<int8_t>(p + i);
        break;
      case Dtype::kU16:
        out[i] = load_le<uint16_t>(p + 2 * i);
        break;
      case Dtype::kI16:
        out[i] = load_le<int16_t>(p + 2 * i);
        break;
      case Dtype::kU32:
        out[i] = load_le<uint32_t>(p + 4 * i);
        break;
      case Dtype::kI32:
        out[i] = load_le<int32_t>(p + 4 * i);
        break;
      case Dtype::kI64:
        out[i] = load_le<int64_t>(p + 8 * i);
        break;
      case Dtype::kU64: {
        const uint64_t v = load_le<uint64_t>(p + 8 * i);
        if (v > static_cast<uint64_t>(std::numeric_limits<int64_t>::max()))
          fail(impl_->path, "tensor \"" + e.name + "\": U64 value does not fit int64");
        out[i] = static_cast<int64_t>(v);
        break;
      }
      default:
        fail(impl_->path, "tensor \"" + e.name + "\" has dtype " +
                              std::string(dtype_name(e.dtype)) + ", expected an integer dtype");
    }
  }
  return out;
}

// ---- writer ---------------------------------------------------------------------------

void SafetensorsWriter::set_metadata(std::string key, std::string value) {
  metadata_[std::move(key)] = std::move(value);
}

void SafetensorsWriter::add_raw(std::string name, Dtype dtype, std::vector<int64_t> shape,
                                std::span<const std::byte> bytes) {
  if (name.empty() || name == "__metadata__")
    throw std::invalid_argument("safetensors writer: invalid tensor name \"" + name + "\"");
  for (const auto& t : tensors_)
    if (t.name == name)
      throw std::invalid_argument("safetensors writer: duplicate tensor \"" + name + "\"");
  const int64_t numel = checked_numel(shape);
  if (numel < 0)
    throw std::invalid_argument("safetensors writer: tensor \"" + name + "\" has bad shape " +
                                shape_string(shape));
  if (bytes.size() != static_cast<size_t>(numel) * dtype_size(dtype))
    throw std::invalid_argument("safetensors writer: tensor \"" + name + "\" " +
                                std::string(dtype_name(dtype)) + shape_string(shape) + " needs " +
                                std::to_string(numel * dtype_size(dtype)) + " bytes, got " +
                                std::to_string(bytes.size()));
  tensors_.push_back(
      Pending{std::move(name), dtype, std::move(shape),
              std::string(reinterpret_cast<const char*>(bytes.data()), bytes.size())});
}

void SafetensorsWriter::add_f32(std::string name, std::vector<int64_t> shape,
                                std::span<const float> data) {
  add_raw(std::move(name), Dtype::kF32, std::move(shape), std::as_bytes(data));
}

void SafetensorsWriter::add_f32_as(std::string name, Dtype dtype, std::vector<int64_t> shape,
                                   std::span<const float> data) {
  if (dtype == Dtype::kF32) return add_f32(std::move(name), std::move(shape), data);
  if (dtype != Dtype::kF16 && dtype != Dtype::kBF16)
    throw std::invalid_argument("safetensors writer: add_f32_as supports F32, F16 and BF16");
  std::vector<uint16_t> half(data.size());
  for (size_t i = 0; i < data.size(); ++i)
    half[i] = dtype == Dtype::kF16 ? f32_to_f16(data[i]) : f32_to_bf16(data[i]);
  add_raw(std::move(name), dtype, std::move(shape), std::as_bytes(std::span<const uint16_t>(half)));
}

void SafetensorsWriter::add_i64(std::string name, std::vector<int64_t> shape,
                                std::span<const int64_t> data) {
  add_raw(std::move(name), Dtype::kI64, std::move(shape), std::as_bytes(data));
}
void SafetensorsWriter::add_i32(std::string name, std::vector<int64_t> shape,
                                std::span<const int32_t> data) {
  add_raw(std::move(name), Dtype::kI32, std::move(shape), std::as_bytes(data));
}
void SafetensorsWriter::add_u8(std::string name, std::vector<int64_t> shape,
                               std::span<const uint8_t> data) {
  add_raw(std::move(name), Dtype::kU8, std::move(shape), std::as_bytes(data));
}

std::string SafetensorsWriter::serialize() const {
  nlohmann::ordered_json header = nlohmann::ordered_json::object();
  if (!metadata_.empty()) {
    nlohmann::ordered_json m = nlohmann::ordered_json::object();
    for (const auto& [k, v] : metadata_) m[k] = v;
    header["__metadata__"] = std::move(m);
  }
  uint64_t offset = 0;
  for (const auto& t : tensors_) {
    nlohmann::ordered_json e;
    e["dtype"] = std::string(dtype_name(t.dtype));
    e["shape"] = t.shape;
    e["data_offsets"] = {offset, offset + t.bytes.size()};
    offset += t.bytes.size();
    header[t.name] = std::move(e);
  }
  std::string h = header.dump();
  h.append((8 - h.size() % 8) % 8, ' ');
  std::string out;
  out.reserve(8 + h.size() + offset);
  const uint64_t n = h.size();
  out.append(reinterpret_cast<const char*>(&n), 8);
  out += h;
  for (const auto& t : tensors_) out += t.bytes;
  return out;
}

void SafetensorsWriter::write(const std::filesystem::path& path) const {
  base::write_file_atomically(path, serialize());
}

}  // namespace vlmhrl::model
