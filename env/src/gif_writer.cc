#include "vlmhrl/env/gif_writer.h"

#include <fcntl.h>
#include <gif_lib.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cstdio>
#include <filesystem>
#include <stdexcept>
#include <unordered_map>

#include "vlmhrl/base/atomic_file.h"
#include "vlmhrl/env/render.h"

namespace vlmhrl::env {
namespace {

std::uint32_t pack(const std::uint8_t* p) {
  return (std::uint32_t{p[0]} << 16) | (std::uint32_t{p[1]} << 8) | p[2];
}

struct ColorCount {
  std::array<int, 3> c;
  long count;
};

// Median cut over the distinct colours (weighted by pixel count): repeatedly split the
// box with the widest channel range at its weighted median.
std::vector<std::array<int, 3>> median_cut(std::vector<ColorCount> colors, int max_colors) {
  struct Box {
    int begin, end;  // [begin, end) in `colors`
  };
  auto range_of = [&](const Box& b, int* axis) {
    std::array<int, 3> lo{255, 255, 255}, hi{0, 0, 0};
    for (int i = b.begin; i < b.end; ++i)
      for (int k = 0; k < 3; ++k) {
        lo[k] = std::min(lo[k], colors[i].c[k]);
        hi[k] = std::max(hi[k], colors[i].c[k]);
      }
    int best = 0;
    for (int k = 1; k < 3; ++k)
      if (hi[k] - lo[k] > hi[best] - lo[best]) best = k;
    *axis = best;
    return hi[best] - lo[best];
  };
  std::vector<Box> boxes{{0, static_cast<int>(colors.size())}};
  while (static_cast<int>(boxes.size()) < max_colors) {
    int pick = -1, pick_axis = 0, pick_range = 0;
    for (int i = 0; i < static_cast<int>(boxes.size()); ++i) {
      if (boxes[i].end - boxes[i].begin < 2) continue;
      int axis = 0;
      int r = range_of(boxes[i], &axis);
      if (r > pick_range) pick = i, pick_axis = axis, pick_range = r;
    }
    if (pick < 0) break;
    Box b = boxes[pick];
    std::sort(
        colors.begin() + b.begin, colors.begin() + b.end,
        [&](const ColorCount& x, const ColorCount& y) { return x.c[pick_axis] < y.c[pick_axis]; });
    long total = 0;
    for (int i = b.begin; i < b.end; ++i) total += colors[i].count;
    long acc = 0;
    int mid = b.begin + 1;
    for (int i = b.begin; i < b.end - 1; ++i) {
      acc += colors[i].count;
      mid = i + 1;
      if (2 * acc >= total) break;
    }
    boxes[pick] = {b.begin, mid};
    boxes.push_back({mid, b.end});
  }
  std::vector<std::array<int, 3>> palette;
  for (const Box& b : boxes) {
    double sum[3] = {0, 0, 0};
    double n = 0;
    for (int i = b.begin; i < b.end; ++i) {
      for (int k = 0; k < 3; ++k) sum[k] += static_cast<double>(colors[i].c[k]) * colors[i].count;
      n += static_cast<double>(colors[i].count);
    }
    palette.push_back({static_cast<int>(sum[0] / n + 0.5), static_cast<int>(sum[1] / n + 0.5),
                       static_cast<int>(sum[2] / n + 0.5)});
  }
  return palette;
}

}  // namespace

PalettedFrame quantize(const Image& frame, int max_colors) {
  if (max_colors < 2 || max_colors > 256)
    throw std::invalid_argument("quantize: max_colors must be 2..256, got " +
                                std::to_string(max_colors));
  const std::size_t n = static_cast<std::size_t>(frame.height) * frame.width;
  std::unordered_map<std::uint32_t, long> histogram;
  for (std::size_t i = 0; i < n; ++i) ++histogram[pack(frame.rgb.data() + 3 * i)];

  PalettedFrame out;
  out.indices.resize(n);
  std::unordered_map<std::uint32_t, std::uint8_t> index_of;
  if (static_cast<int>(histogram.size()) <= max_colors) {
    for (const auto& [rgb, count] : histogram) {
      (void)count;
      index_of[rgb] = static_cast<std::uint8_t>(out.palette.size() / 3);
      out.palette.push_back(static_cast<std::uint8_t>(rgb >> 16));
      out.palette.push_back(static_cast<std::uint8_t>(rgb >> 8));
      out.palette.push_back(static_cast<std::uint8_t>(rgb));
    }
  } else {
    std::vector<ColorCount> colors;
    colors.reserve(histogram.size());
    for (const auto& [rgb, count] : histogram)
      colors.push_back({{static_cast<int>(rgb >> 16), static_cast<int>((rgb >> 8) & 255),
                         static_cast<int>(rgb & 255)},
                        count});
    const auto palette = median_cut(colors, max_colors);
    for (const auto& p : palette)
      for (int k = 0; k < 3; ++k) out.palette.push_back(static_cast<std::uint8_t>(p[k]));
    for (const auto& [rgb, count] : histogram) {
      (void)count;
      const int r = static_cast<int>(rgb >> 16), g = static_cast<int>((rgb >> 8) & 255),
                b = static_cast<int>(rgb & 255);
      int best = 0;
      long best_d = -1;
      for (int i = 0; i < static_cast<int>(palette.size()); ++i) {
        const long dr = r - palette[i][0], dg = g - palette[i][1], db = b - palette[i][2];
        const long d = dr * dr + dg * dg + db * db;
        if (best_d < 0 || d < best_d) best = i, best_d = d;
      }
      index_of[rgb] = static_cast<std::uint8_t>(best);
    }
  }
  for (std::size_t i = 0; i < n; ++i) out.indices[i] = index_of[pack(frame.rgb.data() + 3 * i)];
  return out;
}

struct GifWriter::Impl {
  std::string path;
  std::unique_ptr<base::PendingFile> file;  // the frames go to its temporary file
  int width = 0, height = 0;
  GifFileType* gif = nullptr;
  Image prev;  // the last frame written: later frames store only the changed rectangle

  [[noreturn]] void fail(const std::string& what, int code) {
    throw std::runtime_error("gif: " + what + " failed for '" + path +
                             "': " + GifErrorString(code));
  }
};

GifWriter::GifWriter(const std::string& path, int width, int height) : impl_(new Impl) {
  if (width <= 0 || height <= 0 || width > 65535 || height > 65535)
    throw std::invalid_argument("gif: bad frame size " + std::to_string(width) + "x" +
                                std::to_string(height) + " for '" + path + "'");
  impl_->path = path;
  impl_->file = std::make_unique<base::PendingFile>(path);
  const std::string temp_path = impl_->file->temp_path().string();
  impl_->width = width;
  impl_->height = height;
  // Our own descriptor, so the file gets the usual 0666 & ~umask (giflib would use 0600).
  const int fd = ::open(temp_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0666);
  if (fd < 0) throw std::runtime_error("gif: cannot create '" + temp_path + "'");
  int error = 0;
  impl_->gif = EGifOpenFileHandle(fd, &error);
  if (!impl_->gif) {
    ::close(fd);
    impl_->fail("open", error);
  }
  EGifSetGifVersion(impl_->gif, true);
  if (EGifPutScreenDesc(impl_->gif, width, height, 8, 0, nullptr) == GIF_ERROR)
    impl_->fail("screen descriptor", impl_->gif->Error);
  // Netscape application extension: loop forever.
  static const GifByteType kApp[] = {'N', 'E', 'T', 'S', 'C', 'A', 'P', 'E', '2', '.', '0'};
  static const GifByteType kLoop[] = {1, 0, 0};
  if (EGifPutExtensionLeader(impl_->gif, APPLICATION_EXT_FUNC_CODE) == GIF_ERROR ||
      EGifPutExtensionBlock(impl_->gif, sizeof kApp, kApp) == GIF_ERROR ||
      EGifPutExtensionBlock(impl_->gif, sizeof kLoop, kLoop) == GIF_ERROR ||
      EGifPutExtensionTrailer(impl_->gif) == GIF_ERROR)
    impl_->fail("loop extension", impl_->gif->Error);
}

GifWriter::~GifWriter() {
  if (impl_ && impl_->gif) {
    int error = 0;
    EGifCloseFile(impl_->gif, &error);  // the pending file then removes what was written
  }
}

void GifWriter::add(const Image& frame, int delay_cs) {
  if (!impl_->gif) throw std::runtime_error("gif: add after close for '" + impl_->path + "'");
  if (frame.width != impl_->width || frame.height != impl_->height)
    throw std::invalid_argument("gif: frame " + std::to_string(frame.width) + "x" +
                                std::to_string(frame.height) + " differs from " +
                                std::to_string(impl_->width) + "x" + std::to_string(impl_->height));
  // The rectangle that differs from the previous frame (the whole frame at first; one
  // pixel when nothing changed). Earlier pixels stay (disposal "do not dispose").
  int x0 = 0, y0 = 0, x1 = frame.width - 1, y1 = frame.height - 1;
  if (!impl_->prev.rgb.empty()) {
    x0 = frame.width, y0 = frame.height, x1 = -1, y1 = -1;
    for (int y = 0; y < frame.height; ++y)
      for (int x = 0; x < frame.width; ++x) {
        const std::uint8_t* a = frame.at(y, x);
        const std::uint8_t* b = impl_->prev.at(y, x);
        if (a[0] == b[0] && a[1] == b[1] && a[2] == b[2]) continue;
        x0 = std::min(x0, x), x1 = std::max(x1, x), y0 = std::min(y0, y), y1 = std::max(y1, y);
      }
    if (x1 < 0) x0 = y0 = x1 = y1 = 0;
  }
  Image part(y1 - y0 + 1, x1 - x0 + 1);
  for (int y = 0; y < part.height; ++y)
    std::copy_n(frame.at(y0 + y, x0), static_cast<std::size_t>(part.width) * 3, part.at(y, 0));
  impl_->prev = frame;

  const PalettedFrame q = quantize(part, 256);
  int count = static_cast<int>(q.palette.size() / 3);
  int bits = 1;
  while ((1 << bits) < count) ++bits;
  std::vector<GifColorType> colors(std::size_t{1} << bits, GifColorType{0, 0, 0});
  for (int i = 0; i < count; ++i)
    colors[i] = {q.palette[3 * i], q.palette[3 * i + 1], q.palette[3 * i + 2]};
  ColorMapObject* map = GifMakeMapObject(1 << bits, colors.data());
  if (!map) throw std::runtime_error("gif: colour map allocation failed");

  GraphicsControlBlock gcb{};
  gcb.DisposalMode = DISPOSE_DO_NOT;
  gcb.UserInputFlag = false;
  gcb.DelayTime = delay_cs;
  gcb.TransparentColor = NO_TRANSPARENT_COLOR;
  GifByteType ext[4];
  const std::size_t ext_len = EGifGCBToExtension(&gcb, ext);
  bool ok = EGifPutExtension(impl_->gif, GRAPHICS_EXT_FUNC_CODE, static_cast<int>(ext_len), ext) !=
                GIF_ERROR &&
            EGifPutImageDesc(impl_->gif, x0, y0, part.width, part.height, false, map) != GIF_ERROR;
  std::vector<GifPixelType> row(part.width);
  for (int y = 0; ok && y < part.height; ++y) {
    std::copy_n(q.indices.begin() + static_cast<std::ptrdiff_t>(y) * part.width, part.width,
                row.begin());
    ok = EGifPutLine(impl_->gif, row.data(), part.width) != GIF_ERROR;
  }
  GifFreeMapObject(map);
  if (!ok) impl_->fail("write frame", impl_->gif->Error);
}

void GifWriter::close() {
  if (!impl_->gif) return;
  int error = 0;
  const int rc = EGifCloseFile(impl_->gif, &error);
  impl_->gif = nullptr;
  if (rc == GIF_ERROR) impl_->fail("close", error);
  impl_->file->commit();
}

namespace {
// Opens and fully reads a GIF; the caller closes it.
GifFileType* slurp(const std::string& path) {
  int error = 0;
  GifFileType* gif = DGifOpenFileName(path.c_str(), &error);
  if (!gif) throw std::runtime_error("gif: cannot open '" + path + "': " + GifErrorString(error));
  if (DGifSlurp(gif) == GIF_ERROR) {
    const int code = gif->Error;
    DGifCloseFile(gif, &error);
    throw std::runtime_error("gif: cannot read '" + path + "': " + GifErrorString(code));
  }
  return gif;
}
}  // namespace

GifInfo read_gif_info(const std::string& path) {
  GifFileType* gif = slurp(path);
  GifInfo info{gif->SWidth, gif->SHeight, gif->ImageCount};
  int error = 0;
  DGifCloseFile(gif, &error);
  return info;
}

std::vector<Image> read_gif_frames(const std::string& path) {
  GifFileType* gif = slurp(path);
  std::vector<Image> frames;
  Image canvas(gif->SHeight, gif->SWidth);
  for (int k = 0; k < gif->ImageCount; ++k) {
    const SavedImage& si = gif->SavedImages[k];
    const GifImageDesc& d = si.ImageDesc;
    const ColorMapObject* map = d.ColorMap ? d.ColorMap : gif->SColorMap;
    if (!map || d.Interlace || d.Left < 0 || d.Top < 0 || d.Left + d.Width > canvas.width ||
        d.Top + d.Height > canvas.height) {
      int error = 0;
      DGifCloseFile(gif, &error);
      throw std::runtime_error("gif: frame " + std::to_string(k) + " of '" + path +
                               "' is not one this reader handles");
    }
    for (int y = 0; y < d.Height; ++y)
      for (int x = 0; x < d.Width; ++x) {
        const int idx = si.RasterBits[static_cast<std::size_t>(y) * d.Width + x];
        const GifColorType c = map->Colors[idx < map->ColorCount ? idx : 0];
        std::uint8_t* p = canvas.at(d.Top + y, d.Left + x);
        p[0] = c.Red, p[1] = c.Green, p[2] = c.Blue;
      }
    frames.push_back(canvas);
  }
  int error = 0;
  DGifCloseFile(gif, &error);
  return frames;
}

}  // namespace vlmhrl::env
