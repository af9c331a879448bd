// Samplers: stratified (deterministic, partitions the interval), hierarchical inverse-CDF
// (concentrates where the coarse weights are, keeps coarse boundaries), packed grid marches (in
// ray order, exactly the occupied steps of the one marcher, OccupancyGrid::march).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>

#include "core/render/occupancy_grid.h"
#include "core/render/sampler.h"
#include "core/render/volume_renderer.h"

namespace pleno {
namespace {

void expect_well_formed(const SampleBuffer& s, const std::vector<RayInterval>& iv) {
  ASSERT_EQ(s.n_rays(), int64_t(iv.size()));
  ASSERT_EQ(size_t(s.n_samples()), s.t0.size());
  for (int64_t r = 0; r < s.n_rays(); ++r) {
    ASSERT_LE(s.offsets[size_t(r)], s.offsets[size_t(r) + 1]);
    float prev = -std::numeric_limits<float>::infinity();
    for (int64_t i = s.offsets[size_t(r)]; i < s.offsets[size_t(r) + 1]; ++i) {
      EXPECT_GE(s.t0[size_t(i)], prev);
      EXPECT_LE(s.t0[size_t(i)], s.t1[size_t(i)]);
      EXPECT_GE(s.t[size_t(i)], s.t0[size_t(i)]);
      EXPECT_LE(s.t[size_t(i)], s.t1[size_t(i)]);
      EXPECT_GE(s.t0[size_t(i)], iv[size_t(r)].t_near);
      EXPECT_LE(s.t1[size_t(i)], iv[size_t(r)].t_far);
      prev = s.t1[size_t(i)];
    }
  }
}

TEST(Sampler, HashUniformIsInUnitIntervalAndDeterministic) {
  double mean = 0;
  for (uint64_t i = 0; i < 10000; ++i) {
    float u = hash_uniform(3, i, 7);
    ASSERT_GE(u, 0.0f);
    ASSERT_LT(u, 1.0f);
    EXPECT_EQ(u, hash_uniform(3, i, 7));
    mean += u / 10000.0;
  }
  EXPECT_NEAR(mean, 0.5, 0.01);
  EXPECT_NE(hash_uniform(3, 1, 7), hash_uniform(4, 1, 7));
}

TEST(Sampler, StratifiedPartitionsTheInterval) {
  std::vector<RayInterval> iv = {
      {0.5f, 2.5f}, {1.0f, 1.0f}, {3.0f, 2.0f}, {0.0f, std::numeric_limits<float>::infinity()}, {0.0f, 1.0f}};
  for (bool jitter : {false, true}) {
    SampleBuffer s = sample_stratified(iv, StratifiedOptions{8, jitter, 42});
    expect_well_formed(s, iv);
    EXPECT_EQ(s.count(0), 8);
    EXPECT_EQ(s.count(1), 0);  // zero length
    EXPECT_EQ(s.count(2), 0);  // empty
    EXPECT_EQ(s.count(3), 0);  // unbounded
    EXPECT_EQ(s.count(4), 8);
    EXPECT_EQ(s.t0[0], 0.5f);
    EXPECT_EQ(s.t1[7], 2.5f);
    for (int i = 0; i < 7; ++i) EXPECT_EQ(s.t1[size_t(i)], s.t0[size_t(i) + 1]);  // contiguous
    if (!jitter) EXPECT_FLOAT_EQ(s.t[0], 0.5f + 0.125f);
    SampleBuffer again = sample_stratified(iv, StratifiedOptions{8, jitter, 42});
    EXPECT_EQ(again.t, s.t);
  }
  SampleBuffer a = sample_stratified(iv, StratifiedOptions{8, true, 1});
  SampleBuffer b = sample_stratified(iv, StratifiedOptions{8, true, 2});
  EXPECT_NE(a.t, b.t);
}

TEST(Sampler, StratifiedJitterIsAPureFunctionOfSeedRayAndIndex) {
  // Hence independent of the thread partition: each value is recomputed here from (seed, ray, k).
  std::vector<RayInterval> iv;
  for (int i = 0; i < 1000; ++i) iv.push_back({0.01f * i, 0.01f * i + 1.0f});
  SampleBuffer a = sample_stratified(iv, StratifiedOptions{16, true, 9});
  for (int64_t r = 0; r < 1000; r += 37)
    for (int k = 0; k < 16; ++k) {
      const size_t i = size_t(r * 16 + k);
      EXPECT_EQ(a.t[i], a.t0[i] + hash_uniform(9, uint64_t(r), uint64_t(k)) * (a.t1[i] - a.t0[i]));
    }
}

TEST(Sampler, ImportanceConcentratesWhereTheWeightIs) {
  // Coarse: 16 equal segments on [0, 1], all weight in segment 5.
  std::vector<RayInterval> iv = {{0.0f, 1.0f}};
  SampleBuffer coarse = sample_stratified(iv, StratifiedOptions{16, false, 0});
  std::vector<float> w(16, 0.0f);
  w[5] = 0.8f;
  for (bool jitter : {false, true}) {
    ImportanceOptions o;
    o.n_samples = 64;
    o.jitter = jitter;
    o.uniform_mix = 0.0f;
    SampleBuffer fine = sample_importance(coarse.view(), w.data(), o);
    expect_well_formed(fine, iv);
    // Every fine position lands in [5/16, 6/16): that segment is split into 65 pieces.
    int inside = 0;
    for (int64_t i = 0; i < fine.n_samples(); ++i)
      if (fine.t0[size_t(i)] >= 5.0f / 16 && fine.t1[size_t(i)] <= 6.0f / 16 + 1e-7f) ++inside;
    EXPECT_EQ(fine.n_samples(), 16 + 64);
    EXPECT_EQ(inside, 65);
    // Segments are contiguous and cover [0, 1] exactly.
    EXPECT_EQ(fine.t0[0], 0.0f);
    EXPECT_EQ(fine.t1.back(), 1.0f);
    for (int64_t i = 0; i + 1 < fine.n_samples(); ++i) EXPECT_EQ(fine.t1[size_t(i)], fine.t0[size_t(i) + 1]);
  }
}

TEST(Sampler, ImportanceFollowsTheCdf) {
  // Weights linear in the segment index: the fraction of fine samples per segment follows them.
  std::vector<RayInterval> iv = {{0.0f, 4.0f}};
  SampleBuffer coarse = sample_stratified(iv, StratifiedOptions{4, false, 0});
  std::vector<float> w = {0.1f, 0.2f, 0.3f, 0.4f};
  ImportanceOptions o;
  o.n_samples = 1000;
  o.uniform_mix = 0.0f;
  SampleBuffer fine = sample_importance(coarse.view(), w.data(), o);
  int per[4] = {0, 0, 0, 0};
  for (int64_t i = 0; i < fine.n_samples(); ++i) per[std::min(3, int(fine.t0[size_t(i)]))]++;
  for (int k = 0; k < 4; ++k) EXPECT_NEAR(per[k] - 1, 1000 * w[size_t(k)], 2) << k;  // -1: the coarse piece
}

TEST(Sampler, ImportanceWithZeroWeightsIsUniformAndKeepsGaps) {
  // Two coarse segments with a gap between them.
  std::vector<int64_t> off = {0, 2};
  std::vector<float> t0 = {0.0f, 3.0f}, t1 = {1.0f, 4.0f}, w = {0.0f, 0.0f};
  PackedSamples p{1, off.data(), t0.data(), t1.data()};
  ImportanceOptions o;
  o.n_samples = 10;
  SampleBuffer fine = sample_importance(p, w.data(), o);
  EXPECT_EQ(fine.n_samples(), 12);
  for (int64_t i = 0; i < fine.n_samples(); ++i) {
    const float m = 0.5f * (fine.t0[size_t(i)] + fine.t1[size_t(i)]);
    EXPECT_TRUE((m >= 0 && m <= 1) || (m >= 3 && m <= 4)) << m;  // nothing in the gap
  }
}

TEST(Sampler, PackMarchesKeepsEachRaysSegmentsInRayOrder) {
  // Ray r emits r segments [r + k, r + k + 0.5] (none for ray 0), capped at max_samples = 5.
  const int64_t n = 300;
  const SampleBuffer s = pack_marches(n, 5, [](int64_t r, float* t) {
    const int c = int(std::min<int64_t>(r, 5));
    for (int k = 0; k < c; ++k) {
      t[2 * k] = float(r + k);
      t[2 * k + 1] = float(r + k) + 0.5f;
    }
    return c;
  });
  ASSERT_EQ(s.n_rays(), n);
  EXPECT_EQ(s.count(0), 0);
  EXPECT_EQ(s.count(3), 3);
  EXPECT_EQ(s.count(299), 5);
  for (int64_t r = 0; r < n; ++r)
    for (int64_t i = s.offsets[size_t(r)], k = 0; i < s.offsets[size_t(r) + 1]; ++i, ++k) {
      ASSERT_EQ(s.t0[size_t(i)], float(r + k));
      ASSERT_EQ(s.t1[size_t(i)], float(r + k) + 0.5f);
      ASSERT_EQ(s.t[size_t(i)], float(r + k) + 0.25f);  // the midpoint
    }
  EXPECT_EQ(pack_marches(4, 0, [](int64_t, float*) { return 1; }).n_samples(), 0);
  SampleBuffer t = s;
  t.truncate(4);
  EXPECT_EQ(t.n_rays(), 4);
  EXPECT_EQ(t.n_samples(), 0 + 1 + 2 + 3);
  EXPECT_EQ(t.t.size(), size_t(6));
}

// A 128^3 grid over [-1, 1]^3 whose occupied cells are exactly the cube [-0.25, 0.25]^3 (its faces
// lie on cell faces).
OccupancyGrid cube_grid() {
  const int res = 128;
  std::vector<float> v(size_t(res) * res * res, 0.0f);
  for (int z = 0; z < res; ++z)
    for (int y = 0; y < res; ++y)
      for (int x = 0; x < res; ++x)
        if (x >= 48 && x < 80 && y >= 48 && y < 80 && z >= 48 && z < 80) v[(size_t(z) * res + y) * res + x] = 1.0f;
  OccupancyGrid g(res);
  g.set_state(std::move(v), 1);
  return g;
}

TEST(Sampler, GridMarchPlusCompositeMatchesTheExactOpacity) {
  // A cube of constant density: marching the grid skips the empty space and every step inside
  // the cube is kept, so the opacity is the closed form.
  const OccupancyGrid g = cube_grid();
  const Eigen::AlignedBox3f box(Eigen::Vector3f::Constant(-1), Eigen::Vector3f::Constant(1));
  RayBatch rays;
  rays.resize(2);
  rays.set(0, Ray{{-3, 0.1f, 0.05f}, {1, 0, 0}});
  rays.set(1, Ray{{-3, 0.6f, 0.05f}, {1, 0, 0}});  // passes beside the cube
  const std::vector<RayInterval> iv = intersect_aabb(rays, box);
  const float step = 1.0f / 512;
  auto march_one = [&](int64_t r, float* t) {
    // Box units: [-1, 1] -> [0, 1] is p / 2 + 0.5.
    const Eigen::Vector3f o = rays.origin(r) * 0.5f + Eigen::Vector3f::Constant(0.5f), d = rays.direction(r) * 0.5f;
    return g.march(o.data(), d.data(), iv[size_t(r)].t_near, iv[size_t(r)].t_far, step, 0.0f, 4096, t);
  };
  const SampleBuffer s = pack_marches(2, 4096, march_one);
  expect_well_formed(s, iv);
  EXPECT_EQ(s.count(0), 256);
  EXPECT_EQ(s.count(1), 0);
  std::vector<float> sigma(size_t(s.n_samples()), 4.0f), rgb(size_t(s.n_samples()) * 3, 1.0f);
  CompositeResult r = composite(s.view(), sigma.data(), rgb.data(), CompositeOptions{});
  EXPECT_NEAR(r.opacity[0], 1 - std::exp(-4.0 * 0.5), 1e-5);
  EXPECT_EQ(r.opacity[1], 0.0f);
  // Packed marches are the single-ray marches, in ray order.
  std::vector<float> one(2 * 4096);
  const int c = march_one(0, one.data());
  ASSERT_EQ(c, 256);
  for (int k = 0; k < c; ++k) {
    EXPECT_EQ(s.t0[size_t(k)], one[2 * size_t(k)]);
    EXPECT_EQ(s.t1[size_t(k)], one[2 * size_t(k) + 1]);
  }
}

}  // namespace
}  // namespace pleno
