#include "vlmhrl/base/image_codec.h"

#include <png.h>

#include <csetjmp>
#include <cstdio>
#include <cstring>
// jpeglib.h needs size_t and FILE declared first.
#include <jpeglib.h>

namespace vlmhrl::base {
namespace {

bool starts_with(std::span<const std::uint8_t> bytes, const char* magic, std::size_t n) {
  return bytes.size() >= n && std::memcmp(bytes.data(), magic, n) == 0;
}

std::string side_error(std::size_t w, std::size_t h, std::size_t max_side) {
  return "image " + std::to_string(w) + "x" + std::to_string(h) + " exceeds the side limit of " +
         std::to_string(max_side);
}

RgbPixels decode_png(std::span<const std::uint8_t> bytes, std::size_t max_side) {
  png_image image;
  std::memset(&image, 0, sizeof image);
  image.version = PNG_IMAGE_VERSION;
  if (!png_image_begin_read_from_memory(&image, bytes.data(), bytes.size())) {
    throw ImageDecodeError(std::string("not a decodable PNG: ") + image.message);
  }
  if (image.width > max_side || image.height > max_side) {
    png_image_free(&image);
    throw ImageDecodeError(side_error(image.width, image.height, max_side));
  }
  image.format = PNG_FORMAT_RGB;
  RgbPixels out;
  out.width = static_cast<int>(image.width);
  out.height = static_cast<int>(image.height);
  out.rgb.resize(PNG_IMAGE_SIZE(image));
  // A null background drops the alpha channel (the colour values are kept as they are).
  if (!png_image_finish_read(&image, nullptr, out.rgb.data(), 0, nullptr)) {
    const std::string message = image.message;
    png_image_free(&image);
    throw ImageDecodeError("not a decodable PNG: " + message);
  }
  return out;
}

// libjpeg reports fatal errors through error_exit, which must not return: it jumps back to
// decode_jpeg with the library's message kept.
struct JpegErrors {
  jpeg_error_mgr mgr;
  std::jmp_buf jump;
  char message[JMSG_LENGTH_MAX];
};

void jpeg_error_exit(j_common_ptr info) {
  auto* errors = reinterpret_cast<JpegErrors*>(info->err);
  info->err->format_message(info, errors->message);
  std::longjmp(errors->jump, 1);
}

void jpeg_ignore_message(j_common_ptr) {}

RgbPixels decode_jpeg(std::span<const std::uint8_t> bytes, std::size_t max_side) {
  jpeg_decompress_struct info;
  JpegErrors errors;
  info.err = jpeg_std_error(&errors.mgr);
  errors.mgr.error_exit = jpeg_error_exit;
  errors.mgr.output_message = jpeg_ignore_message;  // warnings: not to stderr
  errors.message[0] = '\0';
  // Everything the jump may skip past is declared above it; the pixels live in `out`.
  RgbPixels out;
  if (setjmp(errors.jump)) {
    jpeg_destroy_decompress(&info);
    throw ImageDecodeError(std::string("not a decodable JPEG: ") + errors.message);
  }
  jpeg_create_decompress(&info);
  jpeg_mem_src(&info, bytes.data(), static_cast<unsigned long>(bytes.size()));
  jpeg_read_header(&info, TRUE);
  if (info.image_width > max_side || info.image_height > max_side) {
    const std::string message = side_error(info.image_width, info.image_height, max_side);
    jpeg_destroy_decompress(&info);
    throw ImageDecodeError(message);
  }
  info.out_color_space = JCS_RGB;
  jpeg_start_decompress(&info);
  out.width = static_cast<int>(info.output_width);
  out.height = static_cast<int>(info.output_height);
  const std::size_t stride = static_cast<std::size_t>(out.width) * 3;
  out.rgb.resize(stride * out.height);
  while (info.output_scanline < info.output_height) {
    JSAMPROW row = out.rgb.data() + stride * info.output_scanline;
    jpeg_read_scanlines(&info, &row, 1);
  }
  jpeg_finish_decompress(&info);
  jpeg_destroy_decompress(&info);
  return out;
}

}  // namespace

std::optional<ImageFormat> sniff_image_format(std::span<const std::uint8_t> bytes) {
  if (starts_with(bytes, "\x89PNG\r\n\x1a\n", 8)) return ImageFormat::kPng;
  if (starts_with(bytes, "\xFF\xD8\xFF", 3)) return ImageFormat::kJpeg;
  return std::nullopt;
}

RgbPixels decode_image(std::span<const std::uint8_t> bytes, ImageFormat format,
                       std::size_t max_side) {
  return format == ImageFormat::kPng ? decode_png(bytes, max_side) : decode_jpeg(bytes, max_side);
}

std::vector<std::uint8_t> encode_png(const RgbPixels& image) {
  if (image.width <= 0 || image.height <= 0 ||
      image.rgb.size() != static_cast<std::size_t>(image.width) * image.height * 3) {
    throw std::invalid_argument("encode_png: image of " + std::to_string(image.width) + "x" +
                                std::to_string(image.height) + " with " +
                                std::to_string(image.rgb.size()) + " bytes");
  }
  png_image png;
  std::memset(&png, 0, sizeof png);
  png.version = PNG_IMAGE_VERSION;
  png.width = static_cast<png_uint_32>(image.width);
  png.height = static_cast<png_uint_32>(image.height);
  png.format = PNG_FORMAT_RGB;
  png_alloc_size_t size = 0;
  if (!png_image_write_get_memory_size(png, size, 0, image.rgb.data(), 0, nullptr)) {
    throw std::runtime_error(std::string("encode_png: ") + png.message);
  }
  std::vector<std::uint8_t> bytes(size);
  if (!png_image_write_to_memory(&png, bytes.data(), &size, 0, image.rgb.data(), 0, nullptr)) {
    throw std::runtime_error(std::string("encode_png: ") + png.message);
  }
  bytes.resize(size);
  return bytes;
}

}  // namespace vlmhrl::base
