// RGB rendering of the gridworld (docs/design/environment.md Appendix A): full-grid frames, the
// agent's-eye view (7x7 tiles) as an image observation for camera-fed agents, captions, and
// episode videos (GIF through giflib, MP4 through OpenCV). OpenCV stays inside the .cc files.
#pragma once

#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "vlmhrl/env/types.h"

namespace vlmhrl::env {

class Env;

// An 8-bit RGB image, row-major H x W x 3 (R, G, B per pixel, no padding).
struct Image {
  int height = 0;
  int width = 0;
  std::vector<std::uint8_t> rgb;

  Image() = default;
  Image(int h, int w) : height(h), width(w), rgb(static_cast<std::size_t>(h) * w * 3, 0) {}
  std::uint8_t* at(int y, int x) {
    return rgb.data() + (static_cast<std::size_t>(y) * width + x) * 3;
  }
  const std::uint8_t* at(int y, int x) const {
    return rgb.data() + (static_cast<std::size_t>(y) * width + x) * 3;
  }
};

inline constexpr int kDefaultTileSize = 32;

// One cell in encoding terms (docs/design/environment.md §4.5): object type index, COLOR_TO_IDX
// colour, state.
// (1,0,0) is an empty cell; (0,0,0) an unseen one (drawn like an empty cell).
struct CellCode {
  std::uint8_t type = 1;
  std::uint8_t color = 0;
  std::uint8_t state = 0;
};

// Draws tiles of one size, 3x supersampled then box-averaged, and caches each distinct
// (cell, agent direction, highlight) tile so that a frame costs little more than copies.
class TileRenderer {
 public:
  explicit TileRenderer(int tile_size = kDefaultTileSize);
  ~TileRenderer();
  TileRenderer(TileRenderer&&) noexcept;
  TileRenderer& operator=(TileRenderer&&) noexcept;

  int tile_size() const;
  // Copies the tile for `cell` (with the agent triangle pointing `agent_dir` when it is
  // 0..3, none when -1; blended 30% toward white when `highlight`) into `out` with its
  // top-left pixel at (px, py). The tile must lie inside `out`.
  void draw(Image& out, int px, int py, CellCode cell, int agent_dir, bool highlight);

 private:
  struct Cache;
  std::unique_ptr<Cache> cache_;
};

// This thread's cached renderer for a tile size (used by the overloads taking a size).
TileRenderer& shared_tiles(int tile_size);

// Renders a width x height grid given as cell codes indexed [x][y][c] (the layout of the
// full-grid encoding, (x*height + y)*3 + c). The agent (at agent_x, agent_y; agent_dir
// 0..3, or agent_dir -1 for none) is drawn over its cell. `highlight`, when not empty,
// holds width*height flags indexed x*height + y.
Image render_cells(int width, int height, std::span<const std::uint8_t> cells, int agent_x,
                   int agent_y, int agent_dir, std::span<const std::uint8_t> highlight,
                   TileRenderer& tiles);

// The agent's-eye image of a symbolic 7x7x3 observation (flattened (vx*7 + vy)*3 + c):
// the agent at view cell (3,6) pointing up, drawn over the carried object, visible cells
// highlighted, unseen cells black. 7*tile x 7*tile pixels.
Image render_observation(std::span<const std::uint8_t> obs, TileRenderer& tiles);
Image render_observation(std::span<const std::uint8_t> obs, int tile_size = kDefaultTileSize);

// Full-grid frame of the current state: every cell, the agent, and (when `highlight`) the
// cells the agent currently sees. width*tile x height*tile pixels.
Image render_full(const Env& env, TileRenderer& tiles, bool highlight = true);
Image render_full(const Env& env, int tile_size = kDefaultTileSize, bool highlight = true);

// The agent's view of the current state as an RGB observation (7*tile x 7*tile x 3).
Image render_agent_view(const Env& env, TileRenderer& tiles);
Image render_agent_view(const Env& env, int tile_size = kDefaultTileSize);

// Returns `frame` with a black band of `lines.size()` text lines above it (white text,
// cv::putText). The band height depends only on the number of lines and the frame width's
// font scale, so frames with equally many lines have equal sizes.
Image add_caption(const Image& frame, const std::vector<std::string>& lines);

// PNG output (written atomically: temp file, then rename) and input. Throw
// std::runtime_error naming the path on failure.
void write_png(const std::string& path, const Image& image);
Image read_png(const std::string& path);
// In-memory forms, for images sent as observations: PNG bytes of an image, and the image
// of PNG or JPEG bytes (throws std::invalid_argument when they do not decode).
std::vector<std::uint8_t> encode_png(const Image& image);
Image decode_image(std::span<const std::uint8_t> bytes);

// Writes an episode as a video: ".gif" through our giflib writer, ".mp4"/".avi" through
// OpenCV's VideoWriter (fourcc mp4v). Every frame must have the first frame's size.
// The file appears (renamed into place) on close().
class EpisodeVideo {
 public:
  EpisodeVideo(const std::string& path, double fps);
  ~EpisodeVideo();
  EpisodeVideo(const EpisodeVideo&) = delete;
  EpisodeVideo& operator=(const EpisodeVideo&) = delete;

  void add(const Image& frame);
  void close();
  int frames() const { return frames_; }

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  int frames_ = 0;
};

}  // namespace vlmhrl::env
