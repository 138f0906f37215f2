// Golden observation vectors (docs/design/environment.md §4.6) and visibility rules (§4.3).
#include <gtest/gtest.h>

#include <sstream>
#include <string>

#include "vlmhrl/env/env.h"

using namespace vlmhrl::env;

namespace {

// Scene S1: 15x8, two rooms of size 8, balls and an open red door at (7,5).
Env scene_s1() {
  Env env;
  env.clear(RoomLayout{8, 1, 2});
  env.wall_rect(0, 0, 15, 8);
  for (int y = 1; y < 7; ++y)
    if (y != 5) env.put_new(Type::Wall, Color::Grey, {7, y});
  env.put_new(Type::Ball, Color::Red, {1, 1});
  env.put_new(Type::Ball, Color::Blue, {2, 4});
  env.put_new(Type::Ball, Color::Green, {12, 1});
  env.put_new(Type::Ball, Color::Purple, {13, 1});
  ObjId door = env.put_new(Type::Door, Color::Red, {7, 5});
  env.mutable_object(door).is_open = true;
  return env;
}

// Rows vy = 0..6, entries "tcs" for vx = 0..6.
std::string render_rows(const uint8_t* obs) {
  std::ostringstream os;
  for (int vy = 0; vy < 7; ++vy) {
    for (int vx = 0; vx < 7; ++vx) {
      if (vx) os << ' ';
      for (int c = 0; c < 3; ++c) os << int(obs[obs_index(vx, vy, c)]);
    }
    os << '\n';
  }
  return os.str();
}

std::string observe_rows(const Env& env) {
  uint8_t obs[kObsSize];
  env.observe(obs);
  return render_rows(obs);
}

}  // namespace

TEST(Observation, GoldenA) {
  Env env = scene_s1();
  env.set_agent({5, 4}, 0);
  EXPECT_EQ(observe_rows(env),
            "100 100 100 100 100 100 250\n"
            "100 100 100 100 100 100 250\n"
            "100 100 100 100 100 100 250\n"
            "100 100 100 100 100 100 250\n"
            "250 250 250 250 400 250 250\n"
            "100 100 100 100 100 100 250\n"
            "100 100 100 100 100 100 250\n");
}

TEST(Observation, GoldenB) {
  Env env = scene_s1();
  env.set_agent({5, 5}, 0);
  EXPECT_EQ(observe_rows(env),
            "100 100 100 100 100 250 000\n"
            "100 100 100 100 100 250 000\n"
            "100 100 100 100 100 250 000\n"
            "100 100 100 100 100 250 000\n"
            "250 250 250 400 250 250 000\n"
            "100 100 100 100 100 250 000\n"
            "100 100 100 100 100 250 000\n");
}

TEST(Observation, GoldenCCarryingKey) {
  Env env = scene_s1();
  env.set_agent({10, 3}, 3);
  ObjId key = env.add_object(Type::Key, Color::Yellow);
  env.set_carrying(key);
  EXPECT_EQ(observe_rows(env),
            "000 000 000 000 000 000 000\n"
            "000 000 000 000 000 000 000\n"
            "000 000 000 000 000 000 000\n"
            "250 250 250 250 250 250 250\n"
            "250 100 100 100 100 610 630\n"
            "250 100 100 100 100 100 100\n"
            "250 100 100 540 100 100 100\n");
  uint8_t obs[kObsSize];
  env.observe(obs);
  const uint8_t head[12] = {0, 0, 0, 0, 0, 0, 0, 0, 0, 2, 5, 0};
  for (int i = 0; i < 12; ++i) EXPECT_EQ(obs[i], head[i]) << i;
}

TEST(Observation, GoldenD) {
  Env env = scene_s1();
  env.set_agent({9, 5}, 2);
  EXPECT_EQ(observe_rows(env),
            "000 250 100 100 100 100 100\n"
            "000 250 100 100 100 100 100\n"
            "000 250 100 100 100 100 100\n"
            "000 250 100 100 100 100 100\n"
            "000 250 250 400 250 250 250\n"
            "000 250 100 100 100 100 100\n"
            "000 250 100 100 100 100 100\n");
}

TEST(Observation, ViewToWorldMatchesRotationConstruction) {
  // The reference's top-left corner per direction plus dir+1 CCW rotations.
  for (int dir = 0; dir < 4; ++dir) {
    Vec2 a{20, 20};
    Vec2 top;
    switch (dir) {
      case 0:
        top = {a.x, a.y - 3};
        break;
      case 1:
        top = {a.x - 3, a.y};
        break;
      case 2:
        top = {a.x - 6, a.y - 3};
        break;
      default:
        top = {a.x - 3, a.y - 6};
        break;
    }
    // Rotate the slice grid (i, j) CCW dir+1 times tracking where each cell lands.
    for (int i = 0; i < 7; ++i)
      for (int j = 0; j < 7; ++j) {
        int u = i, v = j;
        for (int r = 0; r < dir + 1; ++r) {
          int nu = v, nv = 6 - u;
          u = nu, v = nv;
        }
        EXPECT_EQ(view_to_world(a, dir, u, v), (Vec2{top.x + i, top.y + j}))
            << "dir " << dir << " i " << i << " j " << j;
      }
  }
}

TEST(Observation, AgentCellHidesWhatItStandsOn) {
  Env env = scene_s1();
  env.set_agent({7, 5}, 0);  // standing in the open door
  uint8_t obs[kObsSize];
  env.observe(obs);
  EXPECT_EQ(obs[obs_index(3, 6, 0)], 1);
  EXPECT_EQ(obs[obs_index(3, 6, 1)], 0);
  EXPECT_EQ(obs[obs_index(3, 6, 2)], 0);
}

TEST(Observation, BoxContentsNotEncodedAndMaskReported) {
  Env env = scene_s1();
  ObjId box = env.put_new(Type::Box, Color::Green, {5, 2});
  env.mutable_object(box).contains = env.add_object(Type::Key, Color::Red);
  env.set_agent({5, 4}, 3);
  uint8_t obs[kObsSize];
  VisMask m{};
  env.observe(obs, &m);
  EXPECT_EQ(obs[obs_index(3, 4, 0)], 7);
  EXPECT_EQ(obs[obs_index(3, 4, 1)], 1);
  EXPECT_EQ(obs[obs_index(3, 4, 2)], 0);
  for (int vx = 0; vx < 7; ++vx)
    for (int vy = 0; vy < 7; ++vy)
      EXPECT_EQ(m[vx * 7 + vy], obs[obs_index(vx, vy, 0)] != 0) << vx << "," << vy;
  EXPECT_EQ(env.view_to_world(3, 4), (Vec2{5, 2}));
}

TEST(Visibility, OneGapLetsSightSpreadOverTheRowsBeyond) {
  std::array<bool, 49> opaque{};
  for (int vx = 0; vx < 7; ++vx) opaque[vx * 7 + 4] = vx != 4;
  VisMask m = compute_visibility(opaque);
  for (int vx = 0; vx < 7; ++vx)
    for (int vy = 0; vy < 4; ++vy) EXPECT_TRUE(m[vx * 7 + vy]) << vx << "," << vy;
}

TEST(Visibility, ClosedWallRowBlocksEverythingBeyond) {
  std::array<bool, 49> opaque{};
  for (int vx = 0; vx < 7; ++vx) opaque[vx * 7 + 5] = true;
  VisMask m = compute_visibility(opaque);
  for (int vx = 0; vx < 7; ++vx) {
    EXPECT_TRUE(m[vx * 7 + 6]);
    EXPECT_TRUE(m[vx * 7 + 5]);
    for (int vy = 0; vy < 5; ++vy) EXPECT_FALSE(m[vx * 7 + vy]);
  }
}
