// A small animated-GIF writer on top of giflib. Each frame stores only the rectangle that
// changed since the previous one, with its own colour table: the exact colours when the
// rectangle has at most 256 of them (rendered scenes usually do), otherwise a median-cut
// palette with nearest-colour mapping.
#pragma once

#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

namespace vlmhrl::env {

struct Image;

// A palette-indexed frame: `indices` (h*w) into `palette` (r,g,b triples, at most 256).
struct PalettedFrame {
  std::vector<std::uint8_t> indices;
  std::vector<std::uint8_t> palette;
};

// Quantises an RGB frame to at most `max_colors` (2..256) colours.
PalettedFrame quantize(const Image& frame, int max_colors = 256);

class GifWriter {
 public:
  // Opens `path` for writing (frames of width x height, looping forever). Throws
  // std::runtime_error naming the path when giflib cannot open it.
  GifWriter(const std::string& path, int width, int height);
  ~GifWriter();
  GifWriter(const GifWriter&) = delete;
  GifWriter& operator=(const GifWriter&) = delete;

  // Appends a frame shown for `delay_cs` hundredths of a second.
  void add(const Image& frame, int delay_cs);
  // Finishes the file; further add() calls throw.
  void close();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Reads a GIF back (first-frame size and frame count) for checks; throws on failure.
struct GifInfo {
  int width = 0;
  int height = 0;
  int frames = 0;
};
GifInfo read_gif_info(const std::string& path);
// Decodes every frame as shown (each drawn over the previous one), for GIFs as this writer
// writes them (non-interlaced, frames kept); throws on other GIFs or read errors.
std::vector<Image> read_gif_frames(const std::string& path);

}  // namespace vlmhrl::env
