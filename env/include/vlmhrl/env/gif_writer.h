// A small animated-GIF writer on top of giflib. Each frame gets its own colour table:
// the exact colours when a frame has at most 256 of them (rendered scenes usually do),
// otherwise a median-cut palette with nearest-colour mapping.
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

}  // namespace vlmhrl::env
