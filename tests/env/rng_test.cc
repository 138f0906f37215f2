// Our random generator: fixed streams, exact uniform integers.
#include <gtest/gtest.h>

#include <array>

#include "vlmhrl/env/rng.h"

using namespace vlmhrl::env;

TEST(Rng, SplitmixKnownValues) {
  uint64_t s = 0;
  EXPECT_EQ(splitmix64(s), 0xe220a8397b1dcdafULL);
  EXPECT_EQ(splitmix64(s), 0x6e789e6aa1b965f4ULL);
}

TEST(Rng, SameSeedSameStreamAndReseed) {
  Rng a(42), b(42), c(43);
  bool differs = false;
  for (int i = 0; i < 100; ++i) {
    uint64_t x = a.next();
    EXPECT_EQ(x, b.next());
    differs = differs || x != c.next();
  }
  EXPECT_TRUE(differs);
  a.seed_with(7);
  b.seed_with(7);
  EXPECT_EQ(a, b);
}

TEST(Rng, BelowAndRangeStayInBoundsAndCoverAll) {
  Rng r(1);
  std::array<int, 6> counts{};
  for (int i = 0; i < 60000; ++i) {
    uint64_t v = r.below(6);
    ASSERT_LT(v, 6u);
    counts[v]++;
  }
  for (int c : counts) {
    EXPECT_GT(c, 9000);
    EXPECT_LT(c, 11000);
  }
  for (int i = 0; i < 1000; ++i) {
    int v = r.range(-3, 4);
    ASSERT_GE(v, -3);
    ASSERT_LT(v, 4);
  }
  EXPECT_EQ(r.range(5, 5), 5);
  EXPECT_EQ(r.below(1), 0u);
}
