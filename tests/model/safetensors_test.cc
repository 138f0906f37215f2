#include "vlmhrl/model/safetensors.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <string>
#include <vector>

#include "vlmhrl/model/params.h"

namespace vlmhrl::model {
namespace {

namespace fs = std::filesystem;

class SafetensorsTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("vlmhrl_safetensors_test_" +
            std::to_string(::testing::UnitTest::GetInstance()->random_seed()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }

  fs::path write_bytes(const std::string& name, const std::string& bytes) {
    const fs::path p = dir_ / name;
    std::ofstream(p, std::ios::binary) << bytes;
    return p;
  }
  // A file with the given header text (length prefix computed) and data bytes.
  fs::path write_raw(const std::string& header, const std::string& data,
                     const std::string& name = "raw.safetensors") {
    std::string bytes(8, '\0');
    const uint64_t n = header.size();
    std::memcpy(bytes.data(), &n, 8);
    return write_bytes(name, bytes + header + data);
  }
  // Expects open() to throw a runtime_error whose message contains `needle`.
  void expect_rejected(const fs::path& p, const std::string& needle) {
    try {
      SafetensorsFile::open(p);
      ADD_FAILURE() << "accepted " << p << ", expected an error containing \"" << needle << "\"";
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos)
          << "message: " << e.what() << "\nexpected to contain: " << needle;
    }
  }

  fs::path dir_;
};

TEST_F(SafetensorsTest, RoundTripAllWrittenDtypes) {
  SafetensorsWriter w;
  w.set_metadata("config", "{\"n_layer\": 2}");
  w.set_metadata("format", "pt");
  const std::vector<float> f = {1.0f, -2.5f, 3.25f, 0.0f, 1e-3f, 7.0f};
  const std::vector<int64_t> i64 = {-5, 0, 1LL << 40};
  const std::vector<int32_t> i32 = {7, -8};
  const std::vector<uint8_t> u8 = {0, 255, 3};
  w.add_f32("weight", {2, 3}, f);
  w.add_i64("steps", {3}, i64);
  w.add_i32("ints", {2, 1}, i32);
  w.add_u8("bytes", {3}, u8);
  const float scalar = 42.0f;
  w.add_f32("scalar", {}, std::span<const float>(&scalar, 1));
  w.add_f32("empty", {0, 4}, {});
  const fs::path p = dir_ / "rt.safetensors";
  w.write(p);

  const auto file = SafetensorsFile::open(p);
  EXPECT_EQ(file.metadata().at("config"), "{\"n_layer\": 2}");
  EXPECT_EQ(file.metadata().at("format"), "pt");
  ASSERT_EQ(file.tensors().size(), 6u);
  EXPECT_EQ(file.at("weight").shape, (std::vector<int64_t>{2, 3}));
  EXPECT_EQ(file.at("weight").dtype, Dtype::kF32);
  EXPECT_EQ(file.read_f32("weight"), f);
  EXPECT_EQ(file.read_i64("steps"), i64);
  EXPECT_EQ(file.read_i64("ints"), (std::vector<int64_t>{7, -8}));
  EXPECT_EQ(file.read_i64("bytes"), (std::vector<int64_t>{0, 255, 3}));
  EXPECT_EQ(file.at("scalar").numel(), 1);
  EXPECT_EQ(file.read_f32("scalar"), std::vector<float>{42.0f});
  EXPECT_EQ(file.at("empty").numel(), 0);
  EXPECT_EQ(file.find("missing"), nullptr);
  // Dtype mismatches name the tensor.
  try {
    file.read_f32("steps");
    ADD_FAILURE();
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("\"steps\""), std::string::npos) << e.what();
  }
  EXPECT_THROW(file.read_i64("weight"), std::runtime_error);
  EXPECT_THROW(file.at("missing"), std::runtime_error);
  // Header is padded to 8 bytes.
  uint64_t n = 0;
  std::ifstream(p, std::ios::binary).read(reinterpret_cast<char*>(&n), 8);
  EXPECT_EQ(n % 8, 0u);
}

TEST_F(SafetensorsTest, HalfAndBfloatConversions) {
  EXPECT_EQ(f16_to_f32(0x3C00), 1.0f);
  EXPECT_EQ(f16_to_f32(0xC100), -2.5f);
  EXPECT_EQ(f16_to_f32(0x7BFF), 65504.0f);
  EXPECT_EQ(f16_to_f32(0x0001), std::ldexp(1.0f, -24));  // smallest subnormal
  EXPECT_EQ(f16_to_f32(0x03FF), std::ldexp(1023.0f, -24));
  EXPECT_EQ(f16_to_f32(0x0400), std::ldexp(1.0f, -14));  // smallest normal
  EXPECT_TRUE(std::isinf(f16_to_f32(0x7C00)));
  EXPECT_TRUE(std::isnan(f16_to_f32(0x7E00)));
  EXPECT_TRUE(std::signbit(f16_to_f32(0x8000)));
  EXPECT_EQ(bf16_to_f32(0x3F80), 1.0f);
  EXPECT_EQ(bf16_to_f32(0xC020), -2.5f);
  // Every finite half survives f16 -> f32 -> f16.
  for (uint32_t h = 0; h < 0x10000; ++h) {
    if ((h & 0x7C00) == 0x7C00) continue;
    ASSERT_EQ(f32_to_f16(f16_to_f32(static_cast<uint16_t>(h))), h) << h;
  }
  for (uint32_t b = 0; b < 0x10000; ++b) {
    if ((b & 0x7F80) == 0x7F80) continue;
    ASSERT_EQ(f32_to_bf16(bf16_to_f32(static_cast<uint16_t>(b))), b) << b;
  }
  // Round to nearest even.
  EXPECT_EQ(f32_to_f16(1.0f + std::ldexp(1.0f, -11)), 0x3C00);      // tie -> even
  EXPECT_EQ(f32_to_f16(1.0f + 3 * std::ldexp(1.0f, -11)), 0x3C02);  // tie -> even (up)
  EXPECT_EQ(f32_to_f16(1e6f), 0x7C00);

  SafetensorsWriter w;
  const std::vector<float> v = {1.0f, -2.5f, 0.1f, 1000.0f};
  w.add_f32_as("h", Dtype::kF16, {4}, v);
  w.add_f32_as("b", Dtype::kBF16, {2, 2}, v);
  const fs::path p = dir_ / "half.safetensors";
  w.write(p);
  const auto file = SafetensorsFile::open(p);
  EXPECT_EQ(file.at("h").dtype, Dtype::kF16);
  EXPECT_EQ(file.at("b").dtype, Dtype::kBF16);
  const auto h = file.read_f32("h"), b = file.read_f32("b");
  for (size_t i = 0; i < v.size(); ++i) {
    EXPECT_NEAR(h[i], v[i], std::abs(v[i]) * 1e-3);
    EXPECT_NEAR(b[i], v[i], std::abs(v[i]) * 8e-3);
  }
}

TEST_F(SafetensorsTest, AcceptsHandWrittenFilesInAnyOrderWithPadding) {
  // JSON order differs from offset order; header right-padded with spaces; F64 and I32.
  const double d[2] = {0.5, -4.0};
  const int32_t i[1] = {-3};
  std::string data(reinterpret_cast<const char*>(i), 4);
  data += std::string(reinterpret_cast<const char*>(d), 16);
  const std::string header =
      R"({"b":{"dtype":"F64","shape":[2],"data_offsets":[4,20]},)"
      R"("a":{"dtype":"I32","shape":[],"data_offsets":[0,4]},"__metadata__":{"k":"v"}})"
      "      ";
  const auto file = SafetensorsFile::open(write_raw(header, data));
  EXPECT_EQ(file.read_f32("b"), (std::vector<float>{0.5f, -4.0f}));
  EXPECT_EQ(file.read_i64("a"), std::vector<int64_t>{-3});
  EXPECT_EQ(file.metadata().at("k"), "v");
  ASSERT_EQ(file.tensors().size(), 2u);
  EXPECT_EQ(file.tensors()[0].name, "a");  // sorted by name
}

TEST_F(SafetensorsTest, RejectsMalformedFiles) {
  const std::string four(4, 'x'), eight(8, 'x');
  expect_rejected(dir_ / "does-not-exist.safetensors", "cannot open");
  expect_rejected(write_bytes("short", "abc"), "truncated");
  {
    std::string bytes(8, '\0');
    const uint64_t n = 200'000'000;
    std::memcpy(bytes.data(), &n, 8);
    expect_rejected(write_bytes("huge", bytes + "{}"), "100 MB");
  }
  {
    std::string bytes(8, '\0');
    const uint64_t n = 1000;
    std::memcpy(bytes.data(), &n, 8);
    expect_rejected(write_bytes("past", bytes + "{}"), "truncated");
  }
  expect_rejected(write_raw("[1,2]", ""), "start with '{'");
  expect_rejected(write_raw(" {}", ""), "start with '{'");
  expect_rejected(write_raw("{\"a\": ", ""), "not valid JSON");
  expect_rejected(write_raw(R"({"w":{"dtype":"F33","shape":[1],"data_offsets":[0,4]}})", four),
                  "\"w\"");
  expect_rejected(write_raw(R"({"w":{"dtype":"F32","shape":[-1],"data_offsets":[0,4]}})", four),
                  "non-negative");
  // Out of range (the classic truncated checkpoint).
  expect_rejected(write_raw(R"({"w":{"dtype":"F32","shape":[2],"data_offsets":[0,8]}})", four),
                  "tensor \"w\": data_offsets [0,8] past the end");
  // Size disagrees with shape x dtype.
  expect_rejected(write_raw(R"({"w":{"dtype":"F32","shape":[3],"data_offsets":[0,8]}})", eight),
                  "tensor \"w\"");
  expect_rejected(write_raw(R"({"w":{"dtype":"F32","shape":[1],"data_offsets":[4,0]}})", four),
                  "end before begin");
  // Overlap.
  expect_rejected(write_raw(R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[0,8]},)"
                            R"("b":{"dtype":"F32","shape":[1],"data_offsets":[4,8]}})",
                            eight),
                  "overlaps");
  // Hole.
  expect_rejected(write_raw(R"({"a":{"dtype":"F32","shape":[1],"data_offsets":[0,4]},)"
                            R"("b":{"dtype":"F32","shape":[1],"data_offsets":[8,12]}})",
                            eight + four),
                  "hole");
  // Data after the last tensor.
  expect_rejected(write_raw(R"({"a":{"dtype":"F32","shape":[1],"data_offsets":[0,4]}})", eight),
                  "tensors end at 4");
  expect_rejected(write_raw(R"({"__metadata__":{"k":1}})", ""), "not a string");
  expect_rejected(write_raw(R"({"a":{"dtype":"F32","shape":[1]}})", four), "data_offsets");
}

TEST_F(SafetensorsTest, TruncatedCopiesOfAValidFileAreRejected) {
  SafetensorsWriter w;
  std::vector<float> v(100);
  for (size_t i = 0; i < v.size(); ++i) v[i] = static_cast<float>(i);
  w.add_f32("a", {10, 10}, v);
  w.add_f32("b", {5}, std::span<const float>(v).first(5));
  const std::string full = w.serialize();
  EXPECT_NO_THROW(SafetensorsFile::open(write_bytes("full", full)));
  for (size_t cut :
       {size_t{0}, size_t{7}, size_t{8}, size_t{20}, full.size() - 421, full.size() - 1}) {
    EXPECT_THROW(SafetensorsFile::open(write_bytes("cut", full.substr(0, cut))), std::runtime_error)
        << "cut at " << cut;
  }
}

TEST_F(SafetensorsTest, WriterChecksItsInput) {
  SafetensorsWriter w;
  const std::vector<float> v(6, 1.0f);
  EXPECT_THROW(w.add_f32("x", {2, 2}, v), std::invalid_argument);
  w.add_f32("x", {2, 3}, v);
  EXPECT_THROW(w.add_f32("x", {6}, v), std::invalid_argument);
  EXPECT_THROW(w.add_f32("__metadata__", {6}, v), std::invalid_argument);
}

TEST_F(SafetensorsTest, AtomicWriteReplacesAndLeavesNoTemporaries) {
  const fs::path p = dir_ / "ckpt.safetensors";
  for (int round = 0; round < 3; ++round) {
    SafetensorsWriter w;
    const std::vector<float> v(4, static_cast<float>(round));
    w.add_f32("v", {4}, v);
    w.write(p);
    EXPECT_EQ(SafetensorsFile::open(p).read_f32("v")[0], static_cast<float>(round));
  }
  int files = 0;
  for (const auto& entry : fs::directory_iterator(dir_)) {
    ++files;
    EXPECT_EQ(entry.path().filename(), "ckpt.safetensors");
  }
  EXPECT_EQ(files, 1);
  EXPECT_THROW(SafetensorsWriter().write(dir_ / "no-such-dir" / "x"), std::runtime_error);
}

TEST_F(SafetensorsTest, ParamStoreSaveAndLoadByName) {
  ParamStore a;
  const auto w = a.add("layer.weight", {3, 4});
  const auto b = a.add("layer.bias", {4});
  a.finalize();
  for (int i = 0; i < 12; ++i) a.value(w).data[i] = 0.5f * i;
  for (int i = 0; i < 4; ++i) a.value(b).data[i] = -1.0f * i;
  const fs::path p = dir_ / "params.safetensors";
  save_params(p, a, {{"config", "{}"}});

  ParamStore c;
  const auto cb = c.add("layer.bias", {4});
  const auto cw = c.add("layer.weight", {3, 4});
  c.finalize();
  const auto file = SafetensorsFile::open(p);
  EXPECT_EQ(file.metadata().at("config"), "{}");
  const auto report = load_params(file, c);
  EXPECT_EQ(report.loaded.size(), 2u);
  for (int i = 0; i < 12; ++i) EXPECT_EQ(c.value(cw).data[i], 0.5f * i);
  for (int i = 0; i < 4; ++i) EXPECT_EQ(c.value(cb).data[i], -1.0f * i);

  ParamStore wrong;
  wrong.add("layer.weight", {4, 3});
  wrong.add("layer.bias", {4});
  wrong.finalize();
  try {
    load_params(file, wrong);
    ADD_FAILURE();
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("\"layer.weight\" has shape [3,4]"), std::string::npos)
        << e.what();
  }
  ParamStore extra;
  extra.add("layer.weight", {3, 4});
  extra.add("layer.bias", {4});
  extra.add("other", {2});
  extra.finalize();
  EXPECT_THROW(load_params(file, extra), std::runtime_error);
  const auto partial = load_params(file, extra, {.allow_missing = true});
  EXPECT_EQ(partial.missing, std::vector<std::string>{"other"});
  ParamStore fewer;
  fewer.add("layer.bias", {4});
  fewer.finalize();
  EXPECT_THROW(load_params(file, fewer), std::runtime_error);
  EXPECT_EQ(load_params(file, fewer, {.allow_unexpected = true}).unexpected,
            std::vector<std::string>{"layer.weight"});
}

}  // namespace
}  // namespace vlmhrl::model
