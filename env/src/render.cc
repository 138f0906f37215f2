// Tile drawing (docs/design/environment.md Appendix A), grid and observation frames, captions, PNG
// and video output. Nothing here depends on the Env type; render_env.cc adapts Env states.
#include "vlmhrl/env/render.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>
#include <stdexcept>
#include <unordered_map>

#include "vlmhrl/base/atomic_file.h"
#include "vlmhrl/base/image_codec.h"
#include "vlmhrl/env/gif_writer.h"

namespace vlmhrl::env {
namespace {

constexpr int kSubdivs = 3;
// Frames read back are ours or small observations; anything larger is refused.
constexpr std::size_t kMaxDecodedSide = 1 << 14;

struct Rgb {
  int r, g, b;
};

// Indexed by COLOR_TO_IDX: red, green, blue, purple, yellow, grey.
constexpr Rgb kColors[6] = {{255, 0, 0},    {0, 255, 0},   {0, 0, 255},
                            {112, 39, 195}, {255, 255, 0}, {100, 100, 100}};
constexpr Rgb kBlack{0, 0, 0};
constexpr Rgb kGridLine{100, 100, 100};
constexpr Rgb kAgent{255, 0, 0};

// Object type indices (docs/design/environment.md §1.1).
enum : int {
  kUnseen = 0,
  kEmpty = 1,
  kWall = 2,
  kFloor = 3,
  kDoor = 4,
  kKey = 5,
  kBall = 6,
  kBox = 7,
  kGoal = 8,
  kLava = 9
};

Rgb color_of(int idx) {
  return kColors[(idx >= 0 && idx < 6) ? idx : 5];
}
Rgb scaled(Rgb c, double f) {
  return {static_cast<int>(c.r * f), static_cast<int>(c.g * f), static_cast<int>(c.b * f)};
}

// A supersampled square canvas; shapes are tested at pixel centres in [0,1]^2.
struct Canvas {
  int size;
  std::vector<std::uint8_t> px;
  explicit Canvas(int s) : size(s), px(static_cast<std::size_t>(s) * s * 3, 0) {}

  template <class Pred>
  void fill(Pred inside, Rgb c) {
    for (int y = 0; y < size; ++y) {
      const double fy = (y + 0.5) / size;
      for (int x = 0; x < size; ++x) {
        const double fx = (x + 0.5) / size;
        if (!inside(fx, fy)) continue;
        std::uint8_t* p = px.data() + (static_cast<std::size_t>(y) * size + x) * 3;
        p[0] = static_cast<std::uint8_t>(c.r);
        p[1] = static_cast<std::uint8_t>(c.g);
        p[2] = static_cast<std::uint8_t>(c.b);
      }
    }
  }
  void rect(double x0, double x1, double y0, double y1, Rgb c) {
    fill([=](double x, double y) { return x >= x0 && x <= x1 && y >= y0 && y <= y1; }, c);
  }
  void disc(double cx, double cy, double r, Rgb c) {
    fill([=](double x, double y) { return (x - cx) * (x - cx) + (y - cy) * (y - cy) <= r * r; }, c);
  }
  void segment(double x0, double y0, double x1, double y1, double r, Rgb c) {
    fill(
        [=](double x, double y) {
          const double dx = x1 - x0, dy = y1 - y0;
          double t = ((x - x0) * dx + (y - y0) * dy) / (dx * dx + dy * dy);
          t = std::clamp(t, 0.0, 1.0);
          const double ex = x - (x0 + t * dx), ey = y - (y0 + t * dy);
          return ex * ex + ey * ey <= r * r;
        },
        c);
  }
  // The agent triangle pointing +x, rotated by 90 degrees * dir about the tile centre
  // (y grows downward, so dir 1 points down).
  void agent(int dir, Rgb c) {
    const double theta = 0.5 * M_PI * dir;
    const double cs = std::cos(-theta), sn = std::sin(-theta);
    const double ax = 0.12, ay = 0.19, bx = 0.87, by = 0.50, qx = 0.12, qy = 0.81;
    fill(
        [=](double x, double y) {
          // Rotate the sample point back into the unrotated triangle's frame.
          const double rx = x - 0.5, ry = y - 0.5;
          const double px = 0.5 + rx * cs - ry * sn, py = 0.5 + ry * cs + rx * sn;
          const double v0x = qx - ax, v0y = qy - ay, v1x = bx - ax, v1y = by - ay;
          const double v2x = px - ax, v2y = py - ay;
          const double d00 = v0x * v0x + v0y * v0y, d01 = v0x * v1x + v0y * v1y;
          const double d02 = v0x * v2x + v0y * v2y, d11 = v1x * v1x + v1y * v1y;
          const double d12 = v1x * v2x + v1y * v2y;
          const double inv = 1.0 / (d00 * d11 - d01 * d01);
          const double u = (d11 * d02 - d01 * d12) * inv, v = (d00 * d12 - d01 * d02) * inv;
          return u >= 0 && v >= 0 && u + v < 1;
        },
        c);
  }
  void highlight() {
    for (std::uint8_t& v : px) v = static_cast<std::uint8_t>(v + (255 - v) * 3 / 10);
  }
};

void draw_object(Canvas& cv, CellCode cell) {
  const Rgb c = color_of(cell.color);
  switch (cell.type) {
    case kWall:
    case kGoal:
      cv.rect(0, 1, 0, 1, c);
      break;
    case kFloor:
      cv.rect(0.031, 1, 0.031, 1, scaled(c, 0.5));
      break;
    case kLava:
      cv.rect(0, 1, 0, 1, {255, 128, 0});
      for (int i = 0; i < 3; ++i) {
        const double lo = 0.3 + 0.2 * i, hi = 0.4 + 0.2 * i;
        cv.segment(0.1, lo, 0.3, hi, 0.03, kBlack);
        cv.segment(0.3, hi, 0.5, lo, 0.03, kBlack);
        cv.segment(0.5, lo, 0.7, hi, 0.03, kBlack);
        cv.segment(0.7, hi, 0.9, lo, 0.03, kBlack);
      }
      break;
    case kBall:
      cv.disc(0.5, 0.5, 0.31, c);
      break;
    case kBox:
      cv.rect(0.12, 0.88, 0.12, 0.88, c);
      cv.rect(0.18, 0.82, 0.18, 0.82, kBlack);
      cv.rect(0.16, 0.84, 0.47, 0.53, c);
      break;
    case kKey:
      cv.rect(0.50, 0.63, 0.31, 0.88, c);
      cv.rect(0.38, 0.50, 0.59, 0.66, c);
      cv.rect(0.38, 0.50, 0.81, 0.88, c);
      cv.disc(0.56, 0.28, 0.190, c);
      cv.disc(0.56, 0.28, 0.064, kBlack);
      break;
    case kDoor:
      if (cell.state == 0) {  // open
        cv.rect(0.88, 1.00, 0.00, 1.00, c);
        cv.rect(0.92, 0.96, 0.04, 0.96, kBlack);
      } else if (cell.state == 2) {  // locked
        cv.rect(0, 1, 0, 1, c);
        cv.rect(0.06, 0.94, 0.06, 0.94, scaled(c, 0.45));
        cv.rect(0.52, 0.75, 0.50, 0.56, c);
      } else {  // closed
        cv.rect(0, 1, 0, 1, c);
        cv.rect(0.04, 0.96, 0.04, 0.96, kBlack);
        cv.rect(0.08, 0.92, 0.08, 0.92, c);
        cv.rect(0.12, 0.88, 0.12, 0.88, kBlack);
        cv.disc(0.75, 0.50, 0.08, c);
      }
      break;
    default:  // unseen, empty, agent: nothing
      break;
  }
}

std::vector<std::uint8_t> make_tile(int tile, CellCode cell, int agent_dir, bool highlight) {
  Canvas cv(tile * kSubdivs);
  cv.rect(0, 0.031, 0, 1, kGridLine);
  cv.rect(0, 1, 0, 0.031, kGridLine);
  draw_object(cv, cell);
  if (agent_dir >= 0 && agent_dir < 4) cv.agent(agent_dir, kAgent);
  if (highlight) cv.highlight();
  // Box average of each kSubdivs x kSubdivs block, rounded to nearest.
  std::vector<std::uint8_t> out(static_cast<std::size_t>(tile) * tile * 3);
  for (int y = 0; y < tile; ++y)
    for (int x = 0; x < tile; ++x)
      for (int k = 0; k < 3; ++k) {
        int sum = 0;
        for (int dy = 0; dy < kSubdivs; ++dy)
          for (int dx = 0; dx < kSubdivs; ++dx)
            sum += cv.px[((static_cast<std::size_t>(y) * kSubdivs + dy) * cv.size + x * kSubdivs +
                          dx) *
                             3 +
                         k];
        constexpr int n = kSubdivs * kSubdivs;
        out[(static_cast<std::size_t>(y) * tile + x) * 3 + k] =
            static_cast<std::uint8_t>((sum + n / 2) / n);
      }
  return out;
}

cv::Mat to_bgr(const Image& img) {
  cv::Mat rgb(img.height, img.width, CV_8UC3, const_cast<std::uint8_t*>(img.rgb.data()));
  cv::Mat bgr;
  cv::cvtColor(rgb, bgr, cv::COLOR_RGB2BGR);
  return bgr;
}

}  // namespace

struct TileRenderer::Cache {
  int tile;
  std::unordered_map<std::uint32_t, std::vector<std::uint8_t>> tiles;
};

TileRenderer::TileRenderer(int tile_size) : cache_(new Cache{tile_size, {}}) {
  if (tile_size < 1 || tile_size > 512)
    throw std::invalid_argument("render: tile size must be 1..512, got " +
                                std::to_string(tile_size));
}
TileRenderer::~TileRenderer() = default;
TileRenderer::TileRenderer(TileRenderer&&) noexcept = default;
TileRenderer& TileRenderer::operator=(TileRenderer&&) noexcept = default;
int TileRenderer::tile_size() const {
  return cache_->tile;
}

void TileRenderer::draw(Image& out, int px, int py, CellCode cell, int agent_dir, bool highlight) {
  if (cell.type == kUnseen) cell = CellCode{};  // unseen draws like empty
  if (agent_dir < 0 || agent_dir > 3) agent_dir = 4;
  const std::uint32_t key = (std::uint32_t{cell.type} << 24) | (std::uint32_t{cell.color} << 16) |
                            (std::uint32_t{cell.state} << 8) |
                            (static_cast<std::uint32_t>(agent_dir) << 1) | (highlight ? 1u : 0u);
  auto it = cache_->tiles.find(key);
  if (it == cache_->tiles.end())
    it =
        cache_->tiles
            .emplace(key, make_tile(cache_->tile, cell, agent_dir == 4 ? -1 : agent_dir, highlight))
            .first;
  const int t = cache_->tile;
  for (int y = 0; y < t; ++y)
    std::copy_n(it->second.data() + static_cast<std::size_t>(y) * t * 3,
                static_cast<std::size_t>(t) * 3, out.at(py + y, px));
}

Image render_cells(int width, int height, std::span<const std::uint8_t> cells, int agent_x,
                   int agent_y, int agent_dir, std::span<const std::uint8_t> highlight,
                   TileRenderer& tiles) {
  const std::size_t n = static_cast<std::size_t>(width) * height;
  if (width <= 0 || height <= 0 || cells.size() != n * 3)
    throw std::invalid_argument("render_cells: expected " + std::to_string(n * 3) +
                                " cell bytes, got " + std::to_string(cells.size()));
  if (!highlight.empty() && highlight.size() != n)
    throw std::invalid_argument("render_cells: expected " + std::to_string(n) +
                                " highlight flags, got " + std::to_string(highlight.size()));
  const int t = tiles.tile_size();
  Image img(height * t, width * t);
  for (int x = 0; x < width; ++x)
    for (int y = 0; y < height; ++y) {
      const std::size_t i = static_cast<std::size_t>(x) * height + y;
      const CellCode c{cells[3 * i], cells[3 * i + 1], cells[3 * i + 2]};
      const bool agent_here = x == agent_x && y == agent_y;
      tiles.draw(img, x * t, y * t, c, agent_here ? agent_dir : -1,
                 !highlight.empty() && highlight[i] != 0);
    }
  return img;
}

Image render_observation(std::span<const std::uint8_t> obs, TileRenderer& tiles) {
  constexpr std::size_t kObs = kViewSize * kViewSize * 3;
  if (obs.size() != kObs)
    throw std::invalid_argument("render_observation: expected 147 bytes, got " +
                                std::to_string(obs.size()));
  std::uint8_t flags[kViewSize * kViewSize];
  for (int i = 0; i < kViewSize * kViewSize; ++i) flags[i] = obs[3 * i] != kUnseen;
  flags[3 * kViewSize + 6] = 1;  // the agent's own cell is always visible
  return render_cells(kViewSize, kViewSize, obs, 3, 6, 3, flags, tiles);
}

TileRenderer& shared_tiles(int tile_size) {
  // One cache per thread and tile size, so the convenience overloads stay cheap per frame.
  thread_local std::unordered_map<int, TileRenderer> renderers;
  auto it = renderers.find(tile_size);
  if (it == renderers.end()) it = renderers.emplace(tile_size, TileRenderer(tile_size)).first;
  return it->second;
}

Image render_observation(std::span<const std::uint8_t> obs, int tile_size) {
  return render_observation(obs, shared_tiles(tile_size));
}

Image add_caption(const Image& frame, const std::vector<std::string>& lines) {
  const int font = cv::FONT_HERSHEY_SIMPLEX;
  const double scale = std::clamp(frame.width / 900.0, 0.35, 1.0);
  const int thickness = 1;
  int baseline = 0;
  const cv::Size glyph = cv::getTextSize("Ag", font, scale, thickness, &baseline);
  const int line_h = glyph.height + baseline + 6;
  const int band = static_cast<int>(lines.size()) * line_h + (lines.empty() ? 0 : 4);
  Image out(frame.height + band, frame.width);
  std::copy(frame.rgb.begin(), frame.rgb.end(),
            out.rgb.begin() + static_cast<std::ptrdiff_t>(band) * frame.width * 3);
  cv::Mat m(out.height, out.width, CV_8UC3, out.rgb.data());
  for (std::size_t i = 0; i < lines.size(); ++i) {
    const int y = 2 + static_cast<int>(i) * line_h + glyph.height + 3;
    cv::putText(m, lines[i], cv::Point(4, y), font, scale, cv::Scalar(255, 255, 255), thickness,
                cv::LINE_AA);
  }
  return out;
}

std::vector<std::uint8_t> encode_png(const Image& image) {
  base::RgbPixels pixels;
  pixels.width = image.width;
  pixels.height = image.height;
  pixels.rgb = image.rgb;
  return base::encode_png(pixels);
}

Image decode_image(std::span<const std::uint8_t> bytes) {
  const std::optional<base::ImageFormat> format = base::sniff_image_format(bytes);
  if (!format) {
    throw std::invalid_argument("decode_image: " + std::to_string(bytes.size()) +
                                " bytes are not a PNG or JPEG image");
  }
  base::RgbPixels pixels = base::decode_image(bytes, *format, kMaxDecodedSide);
  Image out;
  out.width = pixels.width;
  out.height = pixels.height;
  out.rgb = std::move(pixels.rgb);
  return out;
}

void write_png(const std::string& path, const Image& image) {
  if (image.width <= 0 || image.height <= 0)
    throw std::invalid_argument("write_png: empty image for '" + path + "'");
  const std::vector<std::uint8_t> bytes = encode_png(image);
  base::write_file_atomically(
      path, std::string_view(reinterpret_cast<const char*>(bytes.data()), bytes.size()));
}

Image read_png(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  const std::vector<std::uint8_t> bytes((std::istreambuf_iterator<char>(in)),
                                        std::istreambuf_iterator<char>());
  if (!in.good() && !in.eof()) throw std::runtime_error("read_png: cannot read '" + path + "'");
  try {
    return decode_image(bytes);
  } catch (const std::invalid_argument& e) {
    throw std::runtime_error("read_png: cannot read '" + path + "': " + e.what());
  }
}

struct EpisodeVideo::Impl {
  std::string path, temp;  // temp: the pending file's, where the frames go
  std::unique_ptr<base::PendingFile> file;
  double fps = 4;
  bool gif = false;
  bool closed = false;
  int width = 0, height = 0;
  std::unique_ptr<GifWriter> gif_writer;
  cv::VideoWriter video;
};

EpisodeVideo::EpisodeVideo(const std::string& path, double fps) : impl_(new Impl) {
  if (!(fps > 0)) throw std::invalid_argument("video: fps must be positive");
  std::string ext = std::filesystem::path(path).extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return std::tolower(c); });
  if (ext != ".gif" && ext != ".mp4" && ext != ".avi")
    throw std::invalid_argument("video: output '" + path + "' must end in .gif, .mp4 or .avi");
  impl_->path = path;
  impl_->file = std::make_unique<base::PendingFile>(path);
  impl_->temp = impl_->file->temp_path().string();
  impl_->fps = fps;
  impl_->gif = ext == ".gif";
}

EpisodeVideo::~EpisodeVideo() {
  if (impl_ && !impl_->closed) {
    impl_->gif_writer.reset();
    if (impl_->video.isOpened()) impl_->video.release();
  }  // the pending file removes what was written
}

void EpisodeVideo::add(const Image& frame) {
  if (impl_->closed) throw std::runtime_error("video: add after close for '" + impl_->path + "'");
  if (frames_ == 0) {
    impl_->width = frame.width;
    impl_->height = frame.height;
    if (impl_->gif) {
      impl_->gif_writer = std::make_unique<GifWriter>(impl_->temp, frame.width, frame.height);
    } else {
      // MPEG-4 wants even dimensions; odd frames are padded with black.
      const cv::Size size(frame.width + frame.width % 2, frame.height + frame.height % 2);
      if (!impl_->video.open(impl_->temp, cv::VideoWriter::fourcc('m', 'p', '4', 'v'), impl_->fps,
                             size))
        throw std::runtime_error("video: OpenCV cannot open '" + impl_->temp + "' (mp4v)");
    }
  } else if (frame.width != impl_->width || frame.height != impl_->height) {
    throw std::invalid_argument("video: frame size changed within '" + impl_->path + "'");
  }
  if (impl_->gif) {
    impl_->gif_writer->add(frame, std::max(1, static_cast<int>(std::lround(100.0 / impl_->fps))));
  } else {
    cv::Mat bgr = to_bgr(frame);
    if (frame.width % 2 || frame.height % 2)
      cv::copyMakeBorder(bgr, bgr, 0, frame.height % 2, 0, frame.width % 2, cv::BORDER_CONSTANT,
                         cv::Scalar(0, 0, 0));
    impl_->video.write(bgr);
  }
  ++frames_;
}

void EpisodeVideo::close() {
  if (impl_->closed) return;
  if (frames_ == 0) throw std::runtime_error("video: no frames for '" + impl_->path + "'");
  if (impl_->gif) {
    impl_->gif_writer->close();
    impl_->gif_writer.reset();
  } else {
    impl_->video.release();
  }
  impl_->closed = true;
  impl_->file->commit();
}

}  // namespace vlmhrl::env
