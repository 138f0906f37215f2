// RGB rendering: exact pixels of a few tiles, frame sizes, the agent's-eye view, and the
// PNG / GIF / MP4 writers (files written and read back).
#include <gtest/gtest.h>
#include <unistd.h>

#include <array>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "test_scenes.h"
#include "vlmhrl/env/expert.h"
#include "vlmhrl/env/gif_writer.h"
#include "vlmhrl/env/levels.h"
#include "vlmhrl/env/render.h"

namespace vlmhrl::env {
namespace {

using Rgb = std::array<int, 3>;

Rgb px(const Image& img, int x, int y) {
  const std::uint8_t* p = img.at(y, x);
  return {p[0], p[1], p[2]};
}

// One tile of size 32 for a cell code.
Image tile(CellCode c, int agent_dir = -1, bool highlight = false, int size = 32) {
  TileRenderer r(size);
  Image img(size, size);
  r.draw(img, 0, 0, c, agent_dir, highlight);
  return img;
}

constexpr CellCode kEmptyCell{1, 0, 0};
constexpr Rgb kBlack{0, 0, 0}, kGrey{100, 100, 100}, kRed{255, 0, 0};

std::string temp_dir() {
  // One folder per process: test binaries may run concurrently.
  const auto dir =
      std::filesystem::temp_directory_path() / ("vlmhrl_render_test_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  return dir.string();
}

TEST(RenderTiles, EmptyTileHasTopAndLeftGridLines) {
  const Image t = tile(kEmptyCell);
  ASSERT_EQ(t.width, 32);
  ASSERT_EQ(t.height, 32);
  // The band (x or y) <= 0.031 of the tile: exactly the first pixel row/column at 32 px.
  for (int i = 0; i < 32; ++i) {
    EXPECT_EQ(px(t, i, 0), kGrey) << i;
    EXPECT_EQ(px(t, 0, i), kGrey) << i;
  }
  for (int y = 1; y < 32; ++y)
    for (int x = 1; x < 32; ++x) ASSERT_EQ(px(t, x, y), kBlack) << x << "," << y;
}

TEST(RenderTiles, WallIsSolidGrey) {
  const Image t = tile({2, 5, 0});
  for (int y = 0; y < 32; ++y)
    for (int x = 0; x < 32; ++x) ASSERT_EQ(px(t, x, y), kGrey);
}

TEST(RenderTiles, BallKeyBoxAndDoors) {
  const Image ball = tile({6, 0, 0});  // red ball: disc r 0.31 about the centre
  EXPECT_EQ(px(ball, 16, 16), kRed);
  EXPECT_EQ(px(ball, 16, 6), kRed);    // y = 0.20: inside
  EXPECT_EQ(px(ball, 16, 4), kBlack);  // y = 0.14: outside
  EXPECT_EQ(px(ball, 3, 3), kBlack);

  const Image box = tile({7, 2, 0});  // blue box: frame, black inside, slit across
  EXPECT_EQ(px(box, 4, 8), (Rgb{0, 0, 255}));
  EXPECT_EQ(px(box, 16, 10), kBlack);
  EXPECT_EQ(px(box, 16, 16), (Rgb{0, 0, 255}));  // the slit at y 0.47..0.53

  const Image key = tile({5, 4, 0});  // yellow key: stem x 0.50..0.63
  EXPECT_EQ(px(key, 18, 22), (Rgb{255, 255, 0}));
  EXPECT_EQ(px(key, 18, 9), kBlack);  // the hole of the ring (0.56, 0.28) r 0.064

  const Image closed = tile({4, 1, 1});  // green closed door
  EXPECT_EQ(px(closed, 0, 0), (Rgb{0, 255, 0}));
  EXPECT_EQ(px(closed, 16, 16), kBlack);
  EXPECT_EQ(px(closed, 24, 16), (Rgb{0, 255, 0}));  // handle (0.75, 0.5)

  const Image open = tile({4, 3, 0});  // purple open door: a strip on the right
  EXPECT_EQ(px(open, 31, 16), (Rgb{112, 39, 195}));
  EXPECT_EQ(px(open, 16, 16), kBlack);

  const Image locked = tile({4, 0, 2});  // red locked door: inner at 0.45 x colour
  EXPECT_EQ(px(locked, 8, 8), (Rgb{114, 0, 0}));
  EXPECT_EQ(px(locked, 20, 17), kRed);  // key slot x 0.52..0.75, y 0.50..0.56
}

TEST(RenderTiles, AgentTrianglePointsItsDirection) {
  // A point near the triangle's base corner, (0.2, 0.25) for direction 0, rotated with the
  // agent; it is red for that direction and black for the opposite one.
  const int corner[4][2] = {{6, 8}, {23, 6}, {25, 23}, {8, 25}};
  for (int d = 0; d < 4; ++d) {
    const Image t = tile(kEmptyCell, d);
    const Image opposite = tile(kEmptyCell, (d + 2) % 4);
    EXPECT_EQ(px(t, corner[d][0], corner[d][1]), kRed) << "dir " << d;
    EXPECT_EQ(px(opposite, corner[d][0], corner[d][1]), kBlack) << "dir " << d;
    EXPECT_EQ(px(t, 16, 16), kRed) << "dir " << d;  // the centre is always inside
  }
  // The tip of direction 0 at x 0.87: red at x 0.77 on the centre line, black past the
  // tip, a blend of red and black in between (box-averaged).
  const Image east = tile(kEmptyCell, 0);
  EXPECT_EQ(px(east, 24, 15), kRed);
  EXPECT_EQ(px(east, 28, 15), kBlack);
  EXPECT_EQ(px(east, 26, 15), (Rgb{142, 0, 0}));  // 5 of 9 sub-pixels: (5*255 + 4) / 9
}

TEST(RenderTiles, HighlightBlendsThirtyPercentTowardWhite) {
  const Image t = tile(kEmptyCell, -1, true);
  EXPECT_EQ(px(t, 5, 5), (Rgb{76, 76, 76}));     // 0 + 255 * 0.3
  EXPECT_EQ(px(t, 0, 5), (Rgb{146, 146, 146}));  // 100 + 155 * 0.3
}

TEST(RenderTiles, SharedRendererMatchesAFreshOne) {
  TileRenderer fresh(24);
  Image a(24, 24), b(24, 24);
  fresh.draw(a, 0, 0, {7, 3, 0}, 2, true);
  shared_tiles(24).draw(b, 0, 0, {7, 3, 0}, 2, true);
  shared_tiles(24).draw(b, 0, 0, {7, 3, 0}, 2, true);  // cached the second time
  EXPECT_EQ(a.rgb, b.rgb);
  EXPECT_EQ(&shared_tiles(24), &shared_tiles(24));
}

TEST(RenderTiles, TileSizeScales) {
  const Image t = tile({6, 1, 0}, -1, false, 8);
  EXPECT_EQ(t.width, 8);
  EXPECT_EQ(px(t, 4, 4), (Rgb{0, 255, 0}));
  EXPECT_THROW(TileRenderer(0), std::invalid_argument);
}

TEST(RenderFrames, FullGridAndAgentViewSizes) {
  const auto level = make_level("GoToLocalR2");
  Env env;
  level->reset(env, 3);
  const Image full = render_full(env, 32);
  EXPECT_EQ(full.width, 15 * 32);
  EXPECT_EQ(full.height, 8 * 32);
  EXPECT_EQ(full.rgb.size(), std::size_t{15 * 32 * 8 * 32 * 3});
  const Image small = render_full(env, 8, false);
  EXPECT_EQ(small.width, 120);
  EXPECT_EQ(small.height, 64);
  const Image view = render_agent_view(env, 32);
  EXPECT_EQ(view.width, 7 * 32);
  EXPECT_EQ(view.height, 7 * 32);
}

TEST(RenderFrames, FullGridDrawsEveryCellAndHighlightsWhatTheAgentSees) {
  Scene s = testing::load(R"({"x":7,"y":3,"type":"door","color":"red","state":"closed"},
                             {"x":3,"y":2,"type":"ball","color":"green"})",
                          3, 5, 3);
  const Image plain = render_full(s.env, 32, false);
  const Image lit = render_full(s.env, 32, true);
  // Outer wall at (14,7) is never seen from room 0: plain grey in both.
  EXPECT_EQ(px(plain, 14 * 32 + 5, 7 * 32 + 5), kGrey);
  EXPECT_EQ(px(lit, 14 * 32 + 5, 7 * 32 + 5), kGrey);
  // The ball ahead of the agent (3,2) is seen: its centre is highlighted green.
  EXPECT_EQ(px(plain, 3 * 32 + 16, 2 * 32 + 16), (Rgb{0, 255, 0}));
  EXPECT_EQ(px(lit, 3 * 32 + 16, 2 * 32 + 16), (Rgb{76, 255, 76}));
  // The agent at (3,5) points up: red above the centre of its tile.
  EXPECT_EQ(px(plain, 3 * 32 + 16, 5 * 32 + 8), kRed);
  // Room 1 interior (10,3) is behind the closed door: black, not highlighted.
  EXPECT_EQ(px(lit, 10 * 32 + 16, 3 * 32 + 16), kBlack);
}

TEST(RenderFrames, AgentViewMatchesTheSymbolicObservation) {
  Scene s = testing::load(R"({"x":7,"y":3,"type":"door","color":"red","state":"open"},
                             {"x":5,"y":2,"type":"ball","color":"blue"})",
                          5, 5, 3, "null", R"({"type":"key","color":"yellow"})");
  std::array<std::uint8_t, kObsSize> obs;
  s.env.observe(obs.data());
  const Image from_obs = render_observation(obs, 16);
  const Image from_env = render_agent_view(s.env, 16);
  EXPECT_EQ(from_obs.rgb, from_env.rgb);
  // The ball straight ahead, 3 cells up: view cell (3, 3), highlighted.
  EXPECT_EQ(px(from_obs, 3 * 16 + 8, 3 * 16 + 8), (Rgb{76, 76, 255}));
  // The agent's own cell (3, 6): triangle pointing up over the carried yellow key's stem.
  EXPECT_EQ(px(from_obs, 3 * 16 + 8, 6 * 16 + 8), (Rgb{255, 76, 76}));
  // Unseen cells (code 0) render as black tiles with grid lines, not highlighted.
  std::array<std::uint8_t, kObsSize> dark{};
  dark[obs_index(3, 6, 0)] = 1;
  const Image unseen = render_observation(dark, 16);
  EXPECT_EQ(px(unseen, 5, 5), kBlack);
  // At 16 px the grid band covers one of the three sub-pixel columns: 100 / 3.
  EXPECT_EQ(px(unseen, 0, 5), (Rgb{33, 33, 33}));
  EXPECT_EQ(px(unseen, 3 * 16 + 5, 6 * 16 + 5), (Rgb{76, 76, 76}));  // own cell: visible
  EXPECT_THROW(render_observation(std::vector<std::uint8_t>(10), 16), std::invalid_argument);
}

TEST(RenderFrames, CaptionAddsABandAbove) {
  const Image frame = tile(kEmptyCell, -1, false, 64);
  const Image one = add_caption(frame, {"go to the red ball"});
  const Image two = add_caption(frame, {"go to the red ball", "step 3/128 forward"});
  EXPECT_EQ(one.width, 64);
  EXPECT_GT(one.height, 64);
  EXPECT_GT(two.height, one.height);
  // The picture sits unchanged at the bottom.
  EXPECT_EQ(px(two, 40, two.height - 64 + 32), kBlack);
  EXPECT_EQ(px(two, 0, two.height - 64 + 5), kGrey);
  // Some caption pixel is lit.
  int lit = 0;
  for (int y = 0; y < two.height - 64; ++y)
    for (int x = 0; x < 64; ++x) lit += px(two, x, y)[0] > 128;
  EXPECT_GT(lit, 0);
}

TEST(RenderFiles, PngRoundTrip) {
  const auto level = make_level("PassDoorLocalR2");
  Env env;
  level->reset(env, 5);
  const Image img = render_full(env, 32);
  const std::string path = temp_dir() + "/start.png";
  write_png(path, img);
  const Image back = read_png(path);
  EXPECT_EQ(back.width, img.width);
  EXPECT_EQ(back.height, img.height);
  EXPECT_EQ(back.rgb, img.rgb);
  EXPECT_THROW(read_png(temp_dir() + "/missing.png"), std::runtime_error);
}

TEST(RenderFiles, PngBytesForImageObservations) {
  const auto level = make_level("GoToBallNeighborOpenRoomR2");
  Env env;
  level->reset(env, 4);
  const Image view = render_agent_view(env, 16);
  const std::vector<std::uint8_t> png = encode_png(view);
  ASSERT_GT(png.size(), 8u);
  EXPECT_EQ(png[1], 'P');
  EXPECT_EQ(png[2], 'N');
  EXPECT_EQ(png[3], 'G');
  const Image back = decode_image(png);
  EXPECT_EQ(back.width, 7 * 16);
  EXPECT_EQ(back.rgb, view.rgb);
  const std::vector<std::uint8_t> junk(20, 7);
  EXPECT_THROW(decode_image(junk), std::invalid_argument);
}

TEST(RenderFiles, QuantizeIsExactForFewColours) {
  const auto level = make_level("MoveToNeighborClosedRoomR2");
  Env env;
  level->reset(env, 8);
  const Image img = render_full(env, 16);
  const PalettedFrame q = quantize(img);
  ASSERT_LE(q.palette.size(), 256u * 3);
  for (std::size_t i = 0; i < q.indices.size(); ++i)
    for (int c = 0; c < 3; ++c) ASSERT_EQ(q.palette[q.indices[i] * 3 + c], img.rgb[i * 3 + c]);
}

TEST(RenderFiles, QuantizeManyColoursStaysClose) {
  Image grad(64, 64);  // 4096 distinct colours
  for (int y = 0; y < 64; ++y)
    for (int x = 0; x < 64; ++x) {
      std::uint8_t* p = grad.at(y, x);
      p[0] = static_cast<std::uint8_t>(x * 4);
      p[1] = static_cast<std::uint8_t>(y * 4);
      p[2] = static_cast<std::uint8_t>((x + y) * 2);
    }
  const PalettedFrame q = quantize(grad, 256);
  EXPECT_LE(q.palette.size(), 256u * 3);
  long err = 0;
  for (std::size_t i = 0; i < q.indices.size(); ++i)
    for (int c = 0; c < 3; ++c) {
      const int d = int(q.palette[q.indices[i] * 3 + c]) - int(grad.rgb[i * 3 + c]);
      err += d < 0 ? -d : d;
    }
  EXPECT_LT(static_cast<double>(err) / (64 * 64 * 3), 12.0);
}

TEST(RenderFiles, ExpertEpisodeGifReadsBack) {
  const auto level = make_level("DiscoverHiddenBallBlueBoxR2");
  Env env;
  level->reset(env, 2);
  const std::string path = temp_dir() + "/ep.gif";
  std::filesystem::remove(path);
  EpisodeVideo video(path, 4);
  TileRenderer tiles(16);
  std::vector<Image> shown;
  shown.push_back(add_caption(render_full(env, tiles), {env.mission()}));
  video.add(shown.back());
  Expert expert;
  for (;;) {
    const StepResult r = env.step(expert.act(env));
    shown.push_back(add_caption(render_full(env, tiles), {env.mission()}));
    video.add(shown.back());
    if (r.done()) break;
  }
  video.add(shown.back());  // an unchanged frame
  const int frames = video.frames();
  EXPECT_FALSE(std::filesystem::exists(path));  // appears on close
  video.close();
  // Frames store changed rectangles only; decoded, each equals the frame given, exactly.
  shown.push_back(shown.back());
  const std::vector<Image> decoded = read_gif_frames(path);
  ASSERT_EQ(static_cast<int>(decoded.size()), frames);
  EXPECT_EQ(decoded.back().rgb, shown.back().rgb);
  for (std::size_t i = 0; i < decoded.size(); ++i)
    ASSERT_EQ(decoded[i].rgb, shown[i].rgb) << "frame " << i;
  const GifInfo info = read_gif_info(path);
  EXPECT_EQ(info.frames, frames);
  EXPECT_EQ(info.width, 15 * 16);
  EXPECT_GT(info.height, 8 * 16);
  // The GIF89a signature.
  std::FILE* f = std::fopen(path.c_str(), "rb");
  ASSERT_NE(f, nullptr);
  char sig[6];
  ASSERT_EQ(std::fread(sig, 1, 6, f), 6u);
  std::fclose(f);
  EXPECT_EQ(std::string(sig, 6), "GIF89a");
}

TEST(RenderFiles, GifWriterChecksFrameSizes) {
  const std::string path = temp_dir() + "/bad.gif";
  GifWriter gif(path, 32, 32);
  gif.add(tile(kEmptyCell), 10);
  EXPECT_THROW(gif.add(tile(kEmptyCell, -1, false, 16), 10), std::invalid_argument);
  gif.close();
  EXPECT_EQ(read_gif_info(path).frames, 1);
  EXPECT_THROW(EpisodeVideo(temp_dir() + "/x.webm", 4), std::invalid_argument);
}

TEST(RenderFiles, Mp4ThroughOpenCv) {
  const std::string path = temp_dir() + "/ep.mp4";
  std::filesystem::remove(path);
  EpisodeVideo video(path, 4);
  for (int d = 0; d < 8; ++d) video.add(tile(kEmptyCell, d % 4, false, 48));
  video.close();
  ASSERT_TRUE(std::filesystem::exists(path));
  EXPECT_GT(std::filesystem::file_size(path), 100u);
}

}  // namespace
}  // namespace vlmhrl::env
