#include "core/render/occupancy_grid.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "core/camera/rays.h"
#include "core/util/error.h"
#include "core/util/thread_pool.h"

namespace pleno {
namespace {

void small_ball(const float* p, int64_t n, float* sigma);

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

// The refresh runs its per-cell loops on the thread pool: the picked cells, their sample points,
// the merged values and the occupancy are the same for any thread count, and a partial refresh
// measures its fraction of the used cells (3 cascades: the hidden cells are never picked).
TEST(OccupancyGrid, RefreshIsTheSameForAnyThreadCountAndPicksItsFraction) {
  std::vector<float> values;
  double occupied = -1;
  for (int threads : {1, 2, 3}) {
    ThreadPool::set_global_threads(threads);
    OccupancyGrid g(64, 3);
    g.update(small_ball, 0.01f, 11, 0.95f, 0.5f);
    int64_t measured = 0, used = 0;
    for (int64_t i = 0; i < g.cell_count(); ++i) measured += g.values()[size_t(i)] != OccupancyGrid::kUnknown;
    used = g.cell_count() - 2 * (32 * 32 * 32);  // the inner half of cascades 0 and 1 is hidden
    EXPECT_NEAR(double(measured) / double(used), 0.5, 0.01) << threads;
    g.update(small_ball, 0.01f, 12, 0.95f, 0.25f);
    if (values.empty()) {
      values = g.values();
      occupied = g.occupied_fraction();
      continue;
    }
    EXPECT_EQ(g.values(), values) << threads;
    EXPECT_EQ(g.occupied_fraction(), occupied) << threads;
  }
  ThreadPool::set_global_threads(0);
}


// A small ball (radius 0.05 box units) at the centre: a 32^3 grid alone sees it in ~3 cells
// across; with 3 cascades the innermost sees it at 4x finer cells.
void small_ball(const float* p, int64_t n, float* sigma) {
  for (int64_t i = 0; i < n; ++i) {
    const float dx = p[3 * i] - 0.5f, dy = p[3 * i + 1] - 0.5f, dz = p[3 * i + 2] - 0.5f;
    sigma[i] = dx * dx + dy * dy + dz * dz < 0.0025f ? 100.0f : 0.0f;
  }
}

TEST(OccupancyGrid, CascadesLookUpTheFinestContainingLevel) {
  OccupancyGrid g(32, 3);
  EXPECT_EQ(g.cell_count(), 3 * 32 * 32 * 32);
  EXPECT_EQ(g.cascade_of(0.5f, 0.5f, 0.5f), 2);
  EXPECT_EQ(g.cascade_of(0.05f, 0.5f, 0.5f), 0);   // outside the middle half
  EXPECT_EQ(g.cascade_of(0.3f, 0.5f, 0.5f), 1);    // inside [0.25, 0.75), outside [0.375, 0.625)
  EXPECT_EQ(g.cascade_of(0.4f, 0.6f, 0.5f), 2);
  EXPECT_DOUBLE_EQ(g.occupied_fraction(), 1.0);
}

TEST(OccupancyGrid, CascadesResolveASmallObjectFiner) {
  const double truth = 4.0 / 3.0 * M_PI * 0.05 * 0.05 * 0.05;
  OccupancyGrid single(32), cascaded(32, 3);
  single.update(small_ball, 0.01f, 1);
  cascaded.update(small_ball, 0.01f, 1);
  EXPECT_TRUE(cascaded.occupied(0.5f, 0.5f, 0.5f));
  EXPECT_FALSE(cascaded.occupied(0.58f, 0.5f, 0.5f));
  EXPECT_FALSE(cascaded.occupied(0.1f, 0.9f, 0.5f));
  const double err_single = std::fabs(single.occupied_fraction() - truth);
  const double err_cascaded = std::fabs(cascaded.occupied_fraction() - truth);
  EXPECT_LT(err_cascaded, 0.5 * err_single);
  EXPECT_NEAR(cascaded.occupied_fraction(), truth, 0.6 * truth);
}

TEST(OccupancyGrid, ConeSteppingGrowsOutsideTheInnerCascadeOnly) {
  OccupancyGrid g(32, 3);  // full: every cell occupied
  const float o[3] = {-1.0f, 0.5f, 0.5f}, d[3] = {1.0f, 0.0f, 0.0f};
  const float dt = 1.0f / 1024;
  std::vector<float> t(2 * 8192);
  const int n = g.march(o, d, 1.0f, 2.0f, dt, 0.0f, 8192, t.data(), 1.0f / 64);
  ASSERT_GT(n, 0);
  const int fixed = g.march(o, d, 1.0f, 2.0f, dt, 0.0f, 8192, t.data() + 0, 0.0f);
  EXPECT_EQ(fixed, 1024);
  const int n2 = g.march(o, d, 1.0f, 2.0f, dt, 0.0f, 8192, t.data(), 1.0f / 64);
  EXPECT_EQ(n, n2);
  EXPECT_LT(n, fixed);
  float covered = 0;
  for (int i = 0; i < n; ++i) {
    const float a = t[2 * i], b = t[2 * i + 1];
    covered += b - a;
    const float x = o[0] + a;  // box x where the step was chosen
    if (i > 0) {
      EXPECT_NEAR(a, t[2 * i - 1], 1e-5f) << "no gaps in a full grid";
    }
    const int k = g.cascade_of(x, 0.5f, 0.5f);
    if (k == 2) {
      EXPECT_NEAR(b - a, dt, 1e-6f) << "fixed step inside the inner cascade, x=" << x;
    } else {
      EXPECT_LE(b - a, dt * float(1 << (2 - k)) * 1.0001f) << x;
    }
  }
  EXPECT_NEAR(covered, 1.0f, 2 * dt * 4);
}

TEST(OccupancyGrid, CascadedMarchSkipsEmptySpace) {
  OccupancyGrid g(32, 3);
  g.update(small_ball, 0.01f, 3);
  const float o[3] = {0.0f, 0.5f, 0.5f}, d[3] = {1.0f, 0.0f, 0.0f};
  std::vector<float> t(2 * 4096);
  const float dt = 1.0f / 1024;
  for (float cone : {0.0f, 1.0f / 256}) {
    const int n = g.march(o, d, 0.0f, 1.0f, dt, 0.5f, 4096, t.data(), cone);
    ASSERT_GT(n, 0);
    // Innermost cells are 1/128 wide: samples stay within a cell of the ball (x in [0.45, 0.55]).
    for (int i = 0; i < n; ++i) {
      EXPECT_GT(t[2 * i], 0.45f - 1.5f / 128) << cone;
      EXPECT_LT(t[2 * i + 1], 0.55f + 1.5f / 128) << cone;
    }
    EXPECT_NEAR(n * dt, 0.1f, 3.0f / 128) << cone;
  }
}

// Density 100 inside any of three balls of squared radius r2 around `centres`, else 0.
void three_balls(const float (&centres)[3][3], float r2, const float* p, int64_t n, float* sigma) {
  for (int64_t i = 0; i < n; ++i) {
    sigma[i] = 0;
    for (const auto& b : centres) {
      const float dx = p[3 * i] - b[0], dy = p[3 * i + 1] - b[1], dz = p[3 * i + 2] - b[2];
      if (dx * dx + dy * dy + dz * dz < r2) sigma[i] = 100.0f;
    }
  }
}

// Three small balls: most 8^3 blocks of the grid are empty, a few are partly occupied.
constexpr float kBallCentres[3][3] = {{0.3f, 0.3f, 0.4f}, {0.62f, 0.55f, 0.5f}, {0.5f, 0.75f, 0.7f}};
void balls(const float* p, int64_t n, float* sigma) { three_balls(kBallCentres, 0.0064f, p, n, sigma); }

// Three specks about a cell wide, far apart: the march crosses long stretches of empty space in
// a few jumps (cell distances with one cascade, block distances with several), and a jump too
// far would miss a speck.
constexpr float kSpeckCentres[3][3] = {{0.21f, 0.33f, 0.4f}, {0.7f, 0.52f, 0.61f}, {0.45f, 0.8f, 0.18f}};
void specks(const float* p, int64_t n, float* sigma) { three_balls(kSpeckCentres, 0.0003f, p, n, sigma); }

// The lattice points t0 + (jitter + k) dt < t1 whose segment midpoint lies in an occupied cell,
// found one step at a time: what the fixed-step march must emit.
std::vector<float> lattice_walk(const OccupancyGrid& g, const float o[3], const float d[3], float t0, float t1,
                                float dt, float jitter) {
  std::vector<float> ref;
  for (int k = 0;; ++k) {
    const float tk = t0 + (jitter + float(k)) * dt;
    if (!(tk < t1)) break;
    const float tm = tk + 0.5f * dt;
    float p[3];
    for (int a = 0; a < 3; ++a) p[a] = std::clamp(o[a] + tm * d[a], 0.0f, 0.99999f);
    if (g.occupied(p[0], p[1], p[2])) ref.push_back(tk);
  }
  return ref;
}

bool same_samples(const std::vector<float>& t, int n, const std::vector<float>& ref) {
  bool same = n == int(ref.size());
  for (int i = 0; same && i < n; ++i) same = std::fabs(t[2 * size_t(i)] - ref[size_t(i)]) < 1e-4f;
  return same;
}

// The fixed-step march (cubes of empty cells or blocks jumped over) emits exactly the lattice
// points t0 + (jitter + k) dt whose segment midpoint lies in an occupied cell, as walking the
// lattice one step at a time finds them.
TEST(OccupancyGrid, MarchEqualsAStepByStepWalkOfTheLattice) {
  for (int cascades : {1, 2})
    for (const bool sparse : {false, true}) {
    SCOPED_TRACE(cascades);
    SCOPED_TRACE(sparse ? "specks" : "balls");
    OccupancyGrid g(cascades == 1 ? 64 : 32, cascades);
    g.update(sparse ? DensityFn(specks) : DensityFn(balls), 0.01f, 3);
    ASSERT_LT(g.occupied_fraction(), 0.05);
    std::mt19937 rng(11);
    std::uniform_real_distribution<float> u(0.0f, 1.0f);
    const float dt = 1.0f / 1024;
    std::vector<float> t(2 * 4096);
    int64_t total = 0, mismatched_rays = 0;
    for (int ray = 0; ray < 3000; ++ray) {
      // From a point in the box, in a random direction, to the box's far side; every third ray
      // from a face along an axis, whose midpoints land exactly on cascade boundaries.
      const bool axis = ray % 3 == 0;
      const float o[3] = {axis ? 0.0f : u(rng), u(rng), u(rng)};
      float d[3] = {axis ? 1.0f : u(rng) - 0.5f, axis ? 0.0f : u(rng) - 0.5f, axis ? 0.0f : u(rng) - 0.5f};
      if (sparse && !axis) {
        // Aimed at a speck (within about its radius), so the rays find something.
        const float* c = kSpeckCentres[ray % 3];
        for (int a = 0; a < 3; ++a) d[a] = c[a] + 0.03f * (u(rng) - 0.5f) - o[a];
      }
      const float len = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
      for (float& v : d) v /= len;
      float t1 = 1e9f;
      for (int a = 0; a < 3; ++a)
        if (d[a] != 0) t1 = std::min(t1, ((d[a] > 0 ? 1.0f : 0.0f) - o[a]) / d[a]);
      const float jitter = axis ? 0.5f : u(rng);
      const int n = g.march(o, d, 0.0f, t1, dt, jitter, 4096, t.data());
      const std::vector<float> ref = lattice_walk(g, o, d, 0.0f, t1, dt, jitter);
      total += int64_t(ref.size());
      mismatched_rays += !same_samples(t, n, ref);
    }
    EXPECT_GT(total, sparse ? 1000 : 3000) << "the rays should cross the balls";
    // Rounding can move a midpoint within ~1e-6 of a cell face to the other cell (the march
    // adds whole steps, the walk multiplies): allow that for a ray in a thousand.
    EXPECT_LE(mismatched_rays, 3);
  }
}

// Camera rays enter the box from outside and most of their path lies far from anything
// occupied: the march (its jumps over empty space) emits exactly the lattice walk's samples,
// the lattice anchored where the ray enters the box, and a march resumed at a sample's end
// repeats the rest.
TEST(OccupancyGrid, CameraRaysFromOutsideTheBoxGiveTheLatticeWalksSamples) {
  OccupancyGrid g(64, 1);
  g.update(specks, 0.01f, 3);
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  const float dt = 1.0f / 1024;
  std::vector<float> t(2 * 4096);
  int64_t total = 0, mismatched_rays = 0, empty_rays = 0;
  for (int ray = 0; ray < 3000; ++ray) {
    // From a sphere of radius 1.3 around the box's centre, aimed at a speck or anywhere in the box.
    float o[3], d[3];
    float s[3] = {u(rng) - 0.5f, u(rng) - 0.5f, u(rng) - 0.5f};
    const float ls = std::sqrt(s[0] * s[0] + s[1] * s[1] + s[2] * s[2]) + 1e-6f;
    const float* c = kSpeckCentres[ray % 3];
    for (int a = 0; a < 3; ++a) {
      o[a] = 0.5f + 1.3f * s[a] / ls;
      const float target = ray % 2 == 0 ? c[a] + 0.03f * (u(rng) - 0.5f) : u(rng);
      d[a] = target - o[a];
    }
    const float len = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
    for (float& v : d) v /= len;
    const RayInterval box = intersect_aabb(Eigen::Vector3f(o[0], o[1], o[2]), Eigen::Vector3f(d[0], d[1], d[2]),
                                           Eigen::AlignedBox3f(Eigen::Vector3f::Zero(), Eigen::Vector3f::Ones()));
    if (box.empty()) continue;
    const float t0 = box.t_near, t1 = box.t_far;
    const float jitter = u(rng);
    const int n = g.march(o, d, t0, t1, dt, jitter, 4096, t.data());
    const std::vector<float> ref = lattice_walk(g, o, d, t0, t1, dt, jitter);
    total += int64_t(ref.size());
    empty_rays += ref.empty();
    mismatched_rays += !same_samples(t, n, ref);
    // A march resumed at the end of its first sample (the training march's next round) repeats
    // the rest exactly.
    if (n > 1) {
      std::vector<float> rest(2 * 4096);
      const int m = g.march(o, d, t[1], t1, dt, 0.0f, 4096, rest.data());
      ASSERT_EQ(m, n - 1);
      for (int i = 0; i < m; ++i) ASSERT_EQ(rest[2 * size_t(i)], t[2 * size_t(i + 1)]);
    }
  }
  EXPECT_GT(total, 1000) << "the rays aimed at the specks should find them";
  EXPECT_GT(empty_rays, 500) << "most rays aimed anywhere should miss the specks";
  EXPECT_LE(mismatched_rays, 3);
}

// Each cell's distance is the chessboard distance (in cells) to the nearest occupied cell, as a
// search over every occupied cell finds it: grids of a few random cells and of a ball, at sizes
// that are not powers of two (the row scan's shifts), one with the nearest cell farther than 255.
TEST(OccupancyGrid, CellDistancesAreChessboardDistancesToTheNearestOccupiedCell) {
  for (const int res : {13, 40}) {
    for (const int seeds : {1, 3, 25}) {
      SCOPED_TRACE(std::to_string(res) + " cells, " + std::to_string(seeds) + " occupied");
      std::mt19937 rng(uint32_t(res * 100 + seeds));
      std::uniform_int_distribution<int> cell(0, res - 1);
      std::vector<std::array<int, 3>> occ;
      std::vector<float> values(size_t(res) * res * res, 0.0f);
      for (int k = 0; k < seeds; ++k) {
        const std::array<int, 3> c = {cell(rng), cell(rng), cell(rng)};
        occ.push_back(c);
        values[size_t((c[2] * res + c[1]) * res + c[0])] = 1.0f;
      }
      OccupancyGrid g(res);
      g.set_state(values, 1);
      for (int z = 0; z < res; ++z)
        for (int y = 0; y < res; ++y)
          for (int x = 0; x < res; ++x) {
            int best = std::numeric_limits<int>::max();
            for (const auto& c : occ)
              best = std::min(best, std::max({std::abs(x - c[0]), std::abs(y - c[1]), std::abs(z - c[2])}));
            ASSERT_EQ(g.cell_distance(x, y, z), std::min(best, 255)) << x << " " << y << " " << z;
          }
    }
  }
  OccupancyGrid ball_grid(48);
  ball_grid.update(small_ball, 0.01f, 1);
  std::vector<std::array<int, 3>> ball_cells;
  for (int z = 0; z < 48; ++z)
    for (int y = 0; y < 48; ++y)
      for (int x = 0; x < 48; ++x)
        if (ball_grid.occupied_cell(x, y, z)) ball_cells.push_back({x, y, z});
  ASSERT_GT(ball_cells.size(), 8u);
  for (int z = 0; z < 48; ++z)
    for (int y = 0; y < 48; y += 3)
      for (int x = 0; x < 48; ++x) {
        int best = std::numeric_limits<int>::max();
        for (const auto& c : ball_cells)
          best = std::min(best, std::max({std::abs(x - c[0]), std::abs(y - c[1]), std::abs(z - c[2])}));
        ASSERT_EQ(ball_grid.cell_distance(x, y, z), best) << x << " " << y << " " << z;
      }
  // Farther than 255 cells: 255.
  std::vector<float> far(size_t(257) * 257 * 257, 0.0f);
  far[0] = 1.0f;
  OccupancyGrid big(257);
  big.set_state(far, 1);
  EXPECT_EQ(big.cell_distance(254, 10, 3), 254);
  EXPECT_EQ(big.cell_distance(255, 0, 0), 255);
  EXPECT_EQ(big.cell_distance(256, 256, 256), 255);
  // Several cascades march by block distances instead.
  EXPECT_EQ(OccupancyGrid(16, 2).cell_distance(0, 0, 0), -1);
}

// march_many gives every ray exactly march()'s samples, with one cascade (walks interleaved, or
// in vector lanes) and with two (one ray at a time), whatever the rays' room and direction (some
// along axes), and none to rays with nothing to march.
TEST(OccupancyGrid, MarchManyEqualsMarchingEachRayAlone) {
  for (const int cascades : {1, 2}) {
    SCOPED_TRACE(cascades);
    OccupancyGrid g(32, cascades);
    g.update(balls, 0.01f, 5);
    std::mt19937 rng(17);
    std::uniform_real_distribution<float> u(0.0f, 1.0f);
    const float dt = 1.0f / 700;
    const int n = 501;
    std::vector<OccupancyGrid::MarchRay> rays(n);
    std::vector<std::vector<float>> out(n), ref(n);
    std::vector<int> counts(n, -7);
    int64_t total = 0;
    for (int i = 0; i < n; ++i) {
      OccupancyGrid::MarchRay& r = rays[size_t(i)];
      // From a point in the box towards a ball (within about its radius), to the box's far side.
      float len = 0;
      for (int a = 0; a < 3; ++a) {
        r.o[a] = u(rng);
        r.d[a] = kBallCentres[i % 3][a] + 0.1f * (u(rng) - 0.5f) - r.o[a];
        len += r.d[a] * r.d[a];
      }
      for (float& v : r.d) v /= std::sqrt(len);
      if (i % 17 == 0) {
        // Along an axis or a face diagonal: directions with zero components.
        for (float& v : r.d) v = 0.0f;
        r.d[i % 3] = (i / 3) % 2 ? 1.0f : -1.0f;
        if (i % 34 == 0) r.d[(i + 1) % 3] = r.d[i % 3] = std::sqrt(0.5f);
      }
      float exit = 1e9f;
      for (int a = 0; a < 3; ++a)
        if (r.d[a] != 0) exit = std::min(exit, ((r.d[a] > 0 ? 1.0f : 0.0f) - r.o[a]) / r.d[a]);
      r.t0 = i % 7 == 0 ? 0.2f : 0.0f;
      r.t1 = i % 11 == 0 ? 0.0f : exit;  // some rays are empty intervals
      r.jitter = u(rng);
      r.max_samples = i % 5 == 0 ? 3 : (i % 13 == 0 ? 0 : 1000);
      out[size_t(i)].assign(2 * size_t(std::max(1, r.max_samples)), -1.0f);
      ref[size_t(i)] = out[size_t(i)];
      r.t_out = out[size_t(i)].data();
      r.count = &counts[size_t(i)];
    }
    g.march_many(rays.data(), n, dt, cascades > 1 ? 1.0f / 256 : 0.0f);
    for (int i = 0; i < n; ++i) {
      const OccupancyGrid::MarchRay& r = rays[size_t(i)];
      const int m = r.max_samples > 0 && r.t1 > r.t0
                        ? g.march(r.o, r.d, r.t0, r.t1, dt, r.jitter, r.max_samples, ref[size_t(i)].data(),
                                  cascades > 1 ? 1.0f / 256 : 0.0f)
                        : 0;
      ASSERT_EQ(counts[size_t(i)], m) << i;
      for (int k = 0; k < 2 * m; ++k) ASSERT_EQ(out[size_t(i)][size_t(k)], ref[size_t(i)][size_t(k)]) << i;
      total += m;
    }
    EXPECT_GT(total, 10000) << "the rays should cross the balls";
  }
}

// The threshold cap: half the box at 2% opacity a step, half at 0.5%, a corner at 100% (so the
// mean stays above both caps). At instant-ngp's 1% only the 2% half and the specks are sampled;
// at 3%, the specks alone; set_state() applies the cap to loaded values too.
TEST(OccupancyGrid, ThresholdCapSelectsTheCellsAboveIt) {
  auto field = [](const float* p, int64_t n, float* s) {
    for (int64_t i = 0; i < n; ++i) {
      const bool speck = p[3 * i + 1] > 0.75f && p[3 * i + 2] > 0.75f;  // 1/16 of the box: mean ~0.07
      s[i] = (speck ? 1.0f : p[3 * i] > 0.5f ? 0.02f : 0.005f) / 0.01f;  // sigma for a step of 0.01
    }
  };
  OccupancyGrid g(16);
  EXPECT_FLOAT_EQ(g.threshold_cap(), OccupancyGrid::kMaxThreshold);
  g.update(field, 0.01f, 1);
  EXPECT_TRUE(g.occupied(0.9f, 0.1f, 0.1f));
  EXPECT_FALSE(g.occupied(0.1f, 0.1f, 0.1f));
  EXPECT_TRUE(g.occupied(0.1f, 0.9f, 0.9f));
  OccupancyGrid h(16);
  h.set_threshold_cap(0.03f);
  h.update(field, 0.01f, 1);
  EXPECT_FALSE(h.occupied(0.9f, 0.1f, 0.1f));
  EXPECT_TRUE(h.occupied(0.1f, 0.9f, 0.9f));
  OccupancyGrid k(16);
  k.set_threshold_cap(0.03f);
  k.set_state(g.values(), g.updates());
  EXPECT_EQ(k.occupied_fraction(), h.occupied_fraction());
  for (float bad : {0.0f, -0.1f, 1.5f, std::numeric_limits<float>::quiet_NaN()}) {
    try {
      k.set_threshold_cap(bad);
      FAIL() << bad << " accepted";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("occupancy_threshold"), std::string::npos) << e.what();
    }
  }
}

TEST(OccupancyGrid, StateSizeMustMatchCascades) {
  OccupancyGrid g(16, 2);
  EXPECT_THROW(g.set_state(std::vector<float>(16 * 16 * 16, 0.0f), 1), Error);
  g.set_state(std::vector<float>(2 * 16 * 16 * 16, 0.0f), 1);
  EXPECT_GT(g.occupied_fraction(), 0.0);
  EXPECT_THROW(OccupancyGrid(30, 2), Error);
}

// Partial refreshes (a random share of the cells per update, plus training samples fed through
// accumulate) never drop a cell the ground truth marks occupied, and never empty the grid.
TEST(OccupancyGrid, PartialRefreshKeepsEveryTrulyOccupiedCell) {
  const int res = 32;
  OccupancyGrid g(res);
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  for (int k = 0; k < 60; ++k) {
    // Training-like samples: random points, most of them in empty space.
    std::vector<float> pos(3 * 2000), sigma(2000);
    for (float& v : pos) v = u(rng);
    ball(pos.data(), 2000, sigma.data());
    g.accumulate(pos.data(), sigma.data(), 2000, 0.01f);
    g.update(ball, 0.01f, uint64_t(k), 0.95f, 0.1f);
    ASSERT_GT(g.occupied_fraction(), 0.0) << "update " << k;
  }
  // Every cell entirely inside the ball (its farthest corner within the radius) is occupied.
  int inside = 0;
  for (int z = 0; z < res; ++z)
    for (int y = 0; y < res; ++y)
      for (int x = 0; x < res; ++x) {
        float far2 = 0;
        for (int c : {x, y, z}) {
          const float a = std::fabs(float(c) / res - 0.5f), b = std::fabs(float(c + 1) / res - 0.5f);
          far2 += std::max(a, b) * std::max(a, b);
        }
        if (far2 >= 0.04f) continue;
        ++inside;
        EXPECT_TRUE(g.occupied_cell(x, y, z)) << x << " " << y << " " << z;
      }
  EXPECT_GT(inside, 100);
  // And the far corners, which nothing but decay has reached for many updates, are empty.
  EXPECT_FALSE(g.occupied(0.02f, 0.02f, 0.02f));
}

// A cell no update has measured yet counts as occupied: a partial first refresh must not
// cut the scene's unmeasured parts out of the march.
TEST(OccupancyGrid, UnmeasuredCellsStayOccupied) {
  OccupancyGrid g(16);
  g.update([](const float*, int64_t n, float* s) { std::fill(s, s + n, 0.0f); }, 0.01f, 1, 0.95f, 0.0f);
  EXPECT_DOUBLE_EQ(g.occupied_fraction(), 1.0);
  // One measured dense cell, one measured empty cell: the empty one leaves, the rest stay.
  const float p[6] = {0.5f, 0.5f, 0.5f, 0.03f, 0.03f, 0.03f};
  const float s[2] = {100.0f, 0.0f};
  g.accumulate(p, s, 2, 0.01f);
  g.update([](const float*, int64_t n, float* sg) { std::fill(sg, sg + n, 0.0f); }, 0.01f, 2, 0.95f, 0.0f);
  EXPECT_TRUE(g.occupied(0.5f, 0.5f, 0.5f));
  EXPECT_FALSE(g.occupied(0.03f, 0.03f, 0.03f));
  EXPECT_TRUE(g.occupied(0.9f, 0.9f, 0.9f));
}

// accumulate keeps each cell's maximum whatever the order of the samples and the thread count.
TEST(OccupancyGrid, AccumulateIsOrderIndependent) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  std::vector<float> pos(3 * 5000), sigma(5000);
  for (float& v : pos) v = u(rng);
  for (float& v : sigma) v = 10.0f * u(rng);
  OccupancyGrid a(16), b(16);
  a.accumulate(pos.data(), sigma.data(), 5000, 0.01f);
  std::vector<float> rp(pos.rbegin(), pos.rend()), rs(sigma.rbegin(), sigma.rend());
  for (size_t i = 0; i < 5000; ++i) std::reverse(rp.begin() + 3 * i, rp.begin() + 3 * i + 3);
  b.accumulate(rp.data(), rs.data(), 5000, 0.01f);
  auto zero = [](const float*, int64_t n, float* s) { std::fill(s, s + n, 0.0f); };
  a.update(zero, 0.01f, 1, 0.95f, 0.0f);
  b.update(zero, 0.01f, 1, 0.95f, 0.0f);
  EXPECT_EQ(a.values(), b.values());
  // The value of the cell holding sample 0 is at least that sample's sigma * step.
  const int cx = int(pos[0] * 16), cy = int(pos[1] * 16), cz = int(pos[2] * 16);
  EXPECT_GE(a.values()[size_t((cz * 16 + cy) * 16 + cx)], sigma[0] * 0.01f);
}

}  // namespace
}  // namespace pleno
