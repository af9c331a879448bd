#include "core/occupancy_grid.h"

#include <gtest/gtest.h>

#include <cmath>

namespace pleno {
namespace {

// A ball of density 100 at the centre of the box, radius 0.2.
void ball(const float* p, int64_t n, float* sigma) {
  for (int64_t i = 0; i < n; ++i) {
    const float dx = p[3 * i] - 0.5f, dy = p[3 * i + 1] - 0.5f, dz = p[3 * i + 2] - 0.5f;
    sigma[i] = dx * dx + dy * dy + dz * dz < 0.04f ? 100.0f : 0.0f;
  }
}

TEST(OccupancyGrid, StartsFullAndLearnsABall) {
  OccupancyGrid g(32);
  EXPECT_DOUBLE_EQ(g.occupied_fraction(), 1.0);
  g.update(ball, 0.01f, 1);
  EXPECT_TRUE(g.occupied(0.5f, 0.5f, 0.5f));
  EXPECT_FALSE(g.occupied(0.05f, 0.05f, 0.05f));
  const double ball_fraction = 4.0 / 3.0 * M_PI * 0.008;
  EXPECT_NEAR(g.occupied_fraction(), ball_fraction, 0.02);
}

TEST(OccupancyGrid, NeverCollapsesToEmpty) {
  OccupancyGrid g(16);
  g.update([](const float*, int64_t n, float* s) { std::fill(s, s + n, 0.0f); }, 0.01f, 1);
  EXPECT_GT(g.occupied_fraction(), 0.0);
  // A faint field (below the fixed threshold everywhere): the mean-based threshold keeps its
  // densest cells.
  g.update([](const float* p, int64_t n, float* s) {
    for (int64_t i = 0; i < n; ++i) s[i] = p[3 * i] > 0.5f ? 1e-3f : 0.0f;
  }, 0.01f, 2, 0.0f);
  EXPECT_TRUE(g.occupied(0.9f, 0.5f, 0.5f));
  EXPECT_FALSE(g.occupied(0.1f, 0.5f, 0.5f));
}

TEST(OccupancyGrid, MarchSkipsEmptySpaceButNotTheBall) {
  OccupancyGrid g(64);
  g.update(ball, 0.01f, 3);
  const float o[3] = {0.0f, 0.5f, 0.5f}, d[3] = {1.0f, 0.0f, 0.0f};
  std::vector<float> t(2 * 4096);
  const float dt = 1.0f / 512;
  int n = g.march(o, d, 0.0f, 1.0f, dt, 0.5f, 4096, t.data());
  ASSERT_GT(n, 0);
  // All samples inside the occupied span (ball: x in [0.3, 0.7], padded by a cell).
  for (int i = 0; i < n; ++i) {
    EXPECT_GT(t[2 * i], 0.3f - 2.0f / 64);
    EXPECT_LT(t[2 * i + 1], 0.7f + 2.0f / 64);
  }
  // And the ball itself is covered continuously at the fixed step.
  EXPECT_NEAR(n * dt, 0.4f, 3.0f / 64);
  // Full grid marches the whole segment.
  OccupancyGrid full(64);
  EXPECT_EQ(full.march(o, d, 0.0f, 1.0f, dt, 0.0f, 4096, t.data()), 512);
}

TEST(OccupancyGrid, UpdateIsDeterministic) {
  OccupancyGrid a(16), b(16);
  a.update(ball, 0.01f, 7, 0.95f, 0.5f);
  b.update(ball, 0.01f, 7, 0.95f, 0.5f);
  EXPECT_EQ(a.values(), b.values());
}

}  // namespace
}  // namespace pleno
