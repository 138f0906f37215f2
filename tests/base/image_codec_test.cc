// The PNG/JPEG codec: round trips, the colour types a camera or an image library produces,
// the side limit applied before decoding, and malformed bytes refused with a message.
#include "vlmhrl/base/image_codec.h"

#include <gtest/gtest.h>
#include <png.h>
#include <zlib.h>

#include <cstring>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

namespace vlmhrl::base {
namespace {

std::span<const std::uint8_t> span_of(const std::vector<std::uint8_t>& v) {
  return {v};
}

RgbPixels gradient(int w, int h) {
  RgbPixels img;
  img.width = w;
  img.height = h;
  img.rgb.resize(static_cast<std::size_t>(w) * h * 3);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      std::uint8_t* p = img.rgb.data() + (static_cast<std::size_t>(y) * w + x) * 3;
      p[0] = static_cast<std::uint8_t>(x * 255 / std::max(1, w - 1));
      p[1] = static_cast<std::uint8_t>(y * 255 / std::max(1, h - 1));
      p[2] = static_cast<std::uint8_t>((x + y) % 256);
    }
  return img;
}

// PNG bytes of `channels`-channel 8-bit pixels (1 grey, 4 RGBA), written by libpng directly.
std::vector<std::uint8_t> png_with_channels(int w, int h, int channels,
                                            const std::vector<std::uint8_t>& px) {
  png_image png;
  std::memset(&png, 0, sizeof png);
  png.version = PNG_IMAGE_VERSION;
  png.width = w;
  png.height = h;
  png.format = channels == 1 ? PNG_FORMAT_GRAY : PNG_FORMAT_RGBA;
  png_alloc_size_t size = 0;
  EXPECT_TRUE(png_image_write_get_memory_size(png, size, 0, px.data(), 0, nullptr));
  std::vector<std::uint8_t> bytes(size);
  EXPECT_TRUE(png_image_write_to_memory(&png, bytes.data(), &size, 0, px.data(), 0, nullptr));
  bytes.resize(size);
  return bytes;
}

std::vector<std::uint8_t> jpeg_of(const cv::Mat& m) {
  std::vector<std::uint8_t> buf;
  EXPECT_TRUE(cv::imencode(".jpg", m, buf, {cv::IMWRITE_JPEG_QUALITY, 95}));
  return buf;
}

void put_be32(std::vector<std::uint8_t>& out, std::uint32_t v) {
  for (int s = 24; s >= 0; s -= 8) out.push_back(static_cast<std::uint8_t>(v >> s));
}

void put_chunk(std::vector<std::uint8_t>& out, const char* type, std::vector<std::uint8_t> data) {
  put_be32(out, static_cast<std::uint32_t>(data.size()));
  data.insert(data.begin(), type, type + 4);
  out.insert(out.end(), data.begin(), data.end());
  put_be32(out, static_cast<std::uint32_t>(crc32(0, data.data(), data.size())));
}

// A PNG signature and a valid IHDR chunk claiming w x h; with `pixels`, a first IDAT chunk
// holding one row's worth of compressed data (far too little for the claimed size).
std::vector<std::uint8_t> png_claiming(std::uint32_t w, std::uint32_t h, bool pixels) {
  std::vector<std::uint8_t> out = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  std::vector<std::uint8_t> ihdr;
  put_be32(ihdr, w);
  put_be32(ihdr, h);
  for (std::uint8_t b : {8, 2, 0, 0, 0}) ihdr.push_back(b);  // 8-bit RGB, no interlace
  put_chunk(out, "IHDR", ihdr);
  if (pixels) {
    const std::vector<std::uint8_t> row(4, 0);
    std::vector<std::uint8_t> z(64);
    uLongf z_size = z.size();
    EXPECT_EQ(compress(z.data(), &z_size, row.data(), row.size()), Z_OK);
    z.resize(z_size);
    put_chunk(out, "IDAT", z);
  }
  return out;
}

TEST(ImageCodec, PngRoundTripIsExact) {
  const RgbPixels img = gradient(37, 21);
  const std::vector<std::uint8_t> png = encode_png(img);
  EXPECT_EQ(sniff_image_format(span_of(png)), ImageFormat::kPng);
  const RgbPixels back = decode_image(span_of(png), ImageFormat::kPng, 64);
  EXPECT_EQ(back.width, 37);
  EXPECT_EQ(back.height, 21);
  EXPECT_EQ(back.rgb, img.rgb);
}

TEST(ImageCodec, GreyAndAlphaPngsDecodeToRgb) {
  const std::vector<std::uint8_t> grey = {0, 50, 100, 150, 200, 250};
  const RgbPixels g = decode_image(span_of(png_with_channels(3, 2, 1, grey)), ImageFormat::kPng, 8);
  ASSERT_EQ(g.rgb.size(), 18u);
  for (int i = 0; i < 6; ++i)
    for (int c = 0; c < 3; ++c) EXPECT_EQ(g.rgb[i * 3 + c], grey[i]);
  // Opaque RGBA: the colour comes through unchanged and the alpha channel is dropped.
  const std::vector<std::uint8_t> rgba = {10, 20, 30, 255, 40, 50, 60, 255};
  const RgbPixels a = decode_image(span_of(png_with_channels(2, 1, 4, rgba)), ImageFormat::kPng, 8);
  EXPECT_EQ(a.rgb, (std::vector<std::uint8_t>{10, 20, 30, 40, 50, 60}));
}

TEST(ImageCodec, JpegDecodesColourAndGreyToRgb) {
  const cv::Mat bgr(16, 24, CV_8UC3, cv::Scalar(50, 100, 200));  // RGB (200, 100, 50)
  const std::vector<std::uint8_t> jpg = jpeg_of(bgr);
  EXPECT_EQ(sniff_image_format(span_of(jpg)), ImageFormat::kJpeg);
  const RgbPixels c = decode_image(span_of(jpg), ImageFormat::kJpeg, 64);
  ASSERT_EQ(c.width, 24);
  ASSERT_EQ(c.height, 16);
  for (std::size_t i = 0; i < c.rgb.size(); i += 3) {
    EXPECT_NEAR(c.rgb[i], 200, 3);
    EXPECT_NEAR(c.rgb[i + 1], 100, 3);
    EXPECT_NEAR(c.rgb[i + 2], 50, 3);
  }
  const RgbPixels g =
      decode_image(span_of(jpeg_of(cv::Mat(8, 8, CV_8UC1, cv::Scalar(77)))), ImageFormat::kJpeg, 8);
  ASSERT_EQ(g.rgb.size(), 8u * 8 * 3);
  for (std::uint8_t v : g.rgb) EXPECT_NEAR(v, 77, 2);
}

TEST(ImageCodec, SideLimitIsCheckedBeforeAnyPixelIsDecoded) {
  // A file of a few dozen bytes claiming 100000 x 100000 pixels (30 GB decoded) is refused by its
  // header.
  const std::vector<std::uint8_t> bomb = png_claiming(100000, 100000, true);
  try {
    decode_image(span_of(bomb), ImageFormat::kPng, 4096);
    FAIL() << "no error";
  } catch (const ImageDecodeError& e) {
    EXPECT_NE(std::string(e.what()).find("100000x100000 exceeds the side limit of 4096"),
              std::string::npos)
        << e.what();
  }
  const std::vector<std::uint8_t> jpg = jpeg_of(cv::Mat(40, 20, CV_8UC3, cv::Scalar(1, 2, 3)));
  try {
    decode_image(span_of(jpg), ImageFormat::kJpeg, 32);
    FAIL() << "no error";
  } catch (const ImageDecodeError& e) {
    EXPECT_NE(std::string(e.what()).find("20x40 exceeds the side limit of 32"), std::string::npos)
        << e.what();
  }
}

TEST(ImageCodec, MalformedBytesAreRefusedWithAMessage) {
  const std::vector<std::uint8_t> png = encode_png(gradient(16, 16));
  const std::vector<std::uint8_t> jpg = jpeg_of(cv::Mat(16, 16, CV_8UC3, cv::Scalar(9, 9, 9)));
  const std::vector<std::vector<std::uint8_t>> pngs = {
      {},
      {png.begin(), png.begin() + 8},   // the signature alone
      {png.begin(), png.begin() + 40},  // cut inside the header
      {png.begin(), png.end() - 30},    // cut inside the pixel data
      png_claiming(16, 16, false),      // a header and no pixels
      png_claiming(16, 16, true)};      // too few pixels
  for (const auto& bytes : pngs) {
    try {
      decode_image(span_of(bytes), ImageFormat::kPng, 64);
      ADD_FAILURE() << bytes.size() << " bytes decoded";
    } catch (const ImageDecodeError& e) {
      EXPECT_NE(std::string(e.what()).find("not a decodable PNG"), std::string::npos) << e.what();
    }
  }
  std::vector<std::uint8_t> corrupt = jpg;
  for (std::size_t i = 20; i < corrupt.size(); ++i) corrupt[i] = 0xFF;
  const std::vector<std::vector<std::uint8_t>> jpgs = {
      {0xFF, 0xD8, 0xFF}, {jpg.begin(), jpg.begin() + 30}, corrupt};
  for (const auto& bytes : jpgs) {
    try {
      decode_image(span_of(bytes), ImageFormat::kJpeg, 64);
      ADD_FAILURE() << bytes.size() << " bytes decoded";
    } catch (const ImageDecodeError& e) {
      EXPECT_NE(std::string(e.what()).find("not a decodable JPEG"), std::string::npos) << e.what();
    }
  }
  EXPECT_FALSE(sniff_image_format(span_of(std::vector<std::uint8_t>{'G', 'I', 'F', '8'})));
  RgbPixels wrong = gradient(4, 4);
  wrong.rgb.pop_back();
  EXPECT_THROW(encode_png(wrong), std::invalid_argument);
}

}  // namespace
}  // namespace vlmhrl::base
