// Samplers: stratified (deterministic, partitions the interval), hierarchical inverse-CDF
// (concentrates where the coarse weights are, keeps coarse boundaries), occupancy marching
// (keeps exactly the occupied steps; exponential steps grow with t).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>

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

TEST(Sampler, MarchKeepsExactlyTheOccupiedSteps) {
  RayBatch rays;
  rays.resize(3);
  rays.set(0, Ray{{-2, 0, 0}, {1, 0, 0}});
  rays.set(1, Ray{{-2, 5, 0}, {1, 0, 0}});  // never occupied
  rays.set(2, Ray{{0, 0, 0}, {0, 0, 1}});
  std::vector<RayInterval> iv = {{1.0f, 3.0f}, {1.0f, 3.0f}, {0.0f, 1.0f}};
  // Occupied: the slab 0.25 <= x <= 0.5 (ray 0) and z <= 0.1 (ray 2).
  OccupancyFn occ = [](const Eigen::Vector3f& p) {
    return (p.x() >= 0.25f && p.x() <= 0.5f && std::abs(p.y()) < 1) || (p.z() <= 0.1f && p.x() == 0);
  };
  MarchOptions o;
  o.step = 0.01f;
  SampleBuffer s = march_rays(rays, iv, o, occ);
  expect_well_formed(s, iv);
  EXPECT_EQ(s.count(0), 25);
  EXPECT_EQ(s.count(1), 0);
  EXPECT_EQ(s.count(2), 10);
  for (int64_t i = 0; i < s.count(0); ++i) EXPECT_NEAR(s.t1[size_t(i)] - s.t0[size_t(i)], 0.01f, 1e-6f);
  // The batch callback gives the same samples.
  OccupancyBatchFn batch = [&](const float* p, int64_t n, uint8_t* out) {
    for (int64_t i = 0; i < n; ++i) out[i] = occ(Eigen::Vector3f(p[3 * i], p[3 * i + 1], p[3 * i + 2]));
  };
  SampleBuffer sb = march_rays_batch(rays, iv, o, batch);
  EXPECT_EQ(sb.offsets, s.offsets);
  EXPECT_EQ(sb.t0, s.t0);
  // Everything occupied: the steps partition the interval, the last step clipped.
  o.step = 0.3f;
  SampleBuffer all = march_rays(rays, iv, o, [](const Eigen::Vector3f&) { return true; });
  EXPECT_EQ(all.count(0), 7);
  EXPECT_EQ(all.t1[6], 3.0f);
  EXPECT_NEAR(all.t1[6] - all.t0[6], 0.2f, 1e-6f);
  o.max_samples = 3;
  SampleBuffer capped = march_rays(rays, iv, o, [](const Eigen::Vector3f&) { return true; });
  EXPECT_EQ(capped.count(0), 3);
}

TEST(Sampler, MarchExponentialStepsGrowAndJitterIsDeterministic) {
  RayBatch rays;
  rays.resize(1);
  rays.set(0, Ray{{0, 0, 0}, {0, 0, -1}});
  std::vector<RayInterval> iv = {{0.1f, 100.0f}};
  MarchOptions o;
  o.step = 0.01f;
  o.cone_angle = 1.0f / 16;
  o.max_step = 1.0f;
  SampleBuffer s = march_rays(rays, iv, o, [](const Eigen::Vector3f&) { return true; });
  expect_well_formed(s, iv);
  EXPECT_EQ(s.t1.back(), 100.0f);
  EXPECT_NEAR(s.t1[0] - s.t0[0], 0.01f, 1e-6f);  // near: the minimum step
  const size_t k = size_t(s.n_samples()) - 2;
  EXPECT_NEAR(s.t1[k] - s.t0[k], 1.0f, 1e-4f);  // far: the maximum step
  EXPECT_LT(s.n_samples(), 400);                // vs 9990 fixed steps
  o.jitter = true;
  o.seed = 5;
  SampleBuffer j1 = march_rays(rays, iv, o, [](const Eigen::Vector3f&) { return true; });
  SampleBuffer j2 = march_rays(rays, iv, o, [](const Eigen::Vector3f&) { return true; });
  EXPECT_EQ(j1.t0, j2.t0);
  EXPECT_EQ(j1.t0[0], 0.1f);
  EXPECT_NE(j1.t1[0], s.t1[0]);
}

TEST(Sampler, MarchPlusCompositeMatchesUniformWhenOccupancyIsExact) {
  // A cube of constant density: marching with the exact occupancy skips the empty space and
  // gives the same opacity as dense uniform sampling.
  const Eigen::AlignedBox3f box(Eigen::Vector3f::Constant(-1), Eigen::Vector3f::Constant(1));
  const Eigen::AlignedBox3f cube(Eigen::Vector3f::Constant(-0.25f), Eigen::Vector3f::Constant(0.25f));
  RayBatch rays;
  rays.resize(1);
  rays.set(0, Ray{{-3, 0.1f, 0.05f}, {1, 0, 0}});
  std::vector<RayInterval> iv = intersect_aabb(rays, box);
  MarchOptions o;
  o.step = 1.0f / 512;
  SampleBuffer s = march_rays(rays, iv, o, [&](const Eigen::Vector3f& p) { return cube.contains(p); });
  std::vector<float> sigma(size_t(s.n_samples()), 4.0f), rgb(size_t(s.n_samples()) * 3, 1.0f);
  CompositeResult r = composite(s.view(), sigma.data(), rgb.data(), CompositeOptions{});
  EXPECT_EQ(s.n_samples(), 256);
  EXPECT_NEAR(r.opacity[0], 1 - std::exp(-4.0 * 0.5), 1e-5);
}

}  // namespace
}  // namespace pleno
