// PNG and JPEG bytes to and from 8-bit RGB pixels, through libpng and libjpeg-turbo. The one
// image codec of the project: observations sent as images, rendered frames written as PNG.
// Decoding reads the header first and refuses an image wider or taller than a limit before
// any pixel memory is allocated, so a small file cannot claim gigabytes.
#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>
#include <stdexcept>
#include <string>
#include <vector>

namespace vlmhrl::base {

// Row-major RGB, 3 bytes per pixel: rgb[(y * width + x) * 3 + c].
struct RgbPixels {
  int width = 0;
  int height = 0;
  std::vector<std::uint8_t> rgb;
};

enum class ImageFormat { kPng, kJpeg };

// Bytes that do not decode, or decode to an image past the side limit. The message says
// which, in words a client can act on.
class ImageDecodeError : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

// The format the bytes' signature names, or nothing.
std::optional<ImageFormat> sniff_image_format(std::span<const std::uint8_t> bytes);

// Decodes PNG (any bit depth or colour type; alpha dropped, 16-bit reduced to 8) or JPEG
// (greyscale or colour) to RGB. Throws ImageDecodeError when the bytes are not a valid image
// of `format`, or when either side exceeds `max_side`.
RgbPixels decode_image(std::span<const std::uint8_t> bytes, ImageFormat format,
                       std::size_t max_side);

// PNG bytes of an RGB image. Throws std::invalid_argument when the pixel buffer does not
// match the size.
std::vector<std::uint8_t> encode_png(const RgbPixels& image);

}  // namespace vlmhrl::base
