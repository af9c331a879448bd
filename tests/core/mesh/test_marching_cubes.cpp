// Marching cubes on analytic fields: closed, consistently oriented meshes with the right
// topology (Euler characteristic) and geometry (area, volume) at moderate resolutions.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <random>
#include <set>

#include "core/util/error.h"
#include "core/mesh/marching_cubes.h"
#include "core/util/thread_pool.h"

namespace {

using namespace pleno;

GridSpec cube_grid(double half, int res) {
  const double lo[3] = {-half, -half, -half}, hi[3] = {half, half, half};
  return grid_for_box(lo, hi, res);
}

template <typename F>
ScalarFn pointwise(F f) {
  return [f](const float* p, int64_t n, float* v) {
    for (int64_t i = 0; i < n; ++i) v[i] = f(p[i * 3], p[i * 3 + 1], p[i * 3 + 2]);
  };
}

ScalarFn sphere(float r) {
  return pointwise([r](float x, float y, float z) { return r - std::sqrt(x * x + y * y + z * z); });
}

MarchingCubesOptions sdf_options() {
  MarchingCubesOptions o;
  o.iso = 0.0f;
  o.outside_value = -1.0f;
  return o;
}

TEST(MarchingCubesTable, TrianglesUseExactlyTheCutEdges) {
  for (int config = 0; config < 256; ++config) {
    const std::vector<uint8_t>& t = marching_cubes_triangles(config);
    ASSERT_EQ(t.size() % 3, 0u);
    std::set<int> used(t.begin(), t.end());
    std::set<int> cut;
    // Edge ids as documented in the header.
    for (int axis = 0; axis < 3; ++axis) {
      int k = 0;
      for (int c = 0; c < 8; ++c) {
        if ((c >> axis) & 1) continue;
        const int d = c | (1 << axis);
        if (((config >> c) & 1) != ((config >> d) & 1)) cut.insert(axis * 4 + k);
        ++k;
      }
    }
    EXPECT_EQ(used, cut) << "config " << config;
    if (config == 0 || config == 255) {
      EXPECT_TRUE(t.empty());
    }
  }
}

TEST(MarchingCubes, SphereIsClosedWithTheRightAreaAndVolume) {
  const float r = 0.7f;
  MarchingCubesStats stats;
  Mesh m = marching_cubes(sphere(r), cube_grid(1.0, 64), sdf_options(), &stats);
  const MeshTopology t = mesh_topology(m);
  EXPECT_TRUE(t.closed()) << "boundary " << t.boundary_edges << " non-manifold " << t.non_manifold_edges
                          << " misoriented " << t.misoriented_edges;
  EXPECT_EQ(t.euler_characteristic, 2);
  EXPECT_EQ(t.vertices, m.vertex_count());  // no unused vertices
  // Cell size h = 2/63; the inscribed polyhedron loses O(h^2) relative area. Measured -0.06%
  // (area) and -0.12% (volume); tolerance 0.5%.
  const double area = mesh_area(m), volume = mesh_signed_volume(m);
  EXPECT_NEAR(area / (4 * M_PI * r * r), 1.0, 0.005);
  EXPECT_NEAR(volume / (4.0 / 3.0 * M_PI * r * r * r), 1.0, 0.005);
  EXPECT_EQ(stats.samples_evaluated, 64 * 64 * 64);
  EXPECT_EQ(stats.cells, 65 * 65 * 65);  // with the boundary layer
}

TEST(MarchingCubes, SphereFacesAndNormalsPointOutward) {
  const float r = 0.6f;
  Mesh m = marching_cubes(sphere(r), cube_grid(1.0, 40), sdf_options());
  ASSERT_GT(m.triangle_count(), 100);
  ASSERT_EQ(m.normals.size(), m.positions.size());
  EXPECT_GT(mesh_signed_volume(m), 0.0);
  for (int64_t f = 0; f < m.triangle_count(); ++f) {
    Eigen::Vector3f p[3];
    for (int k = 0; k < 3; ++k)
      p[k] = Eigen::Map<const Eigen::Vector3f>(&m.positions[size_t(m.indices[size_t(f) * 3 + k]) * 3]);
    const Eigen::Vector3f n = (p[1] - p[0]).cross(p[2] - p[0]);
    if (n.norm() < 1e-9f) continue;  // degenerate sliver
    ASSERT_GT(n.normalized().dot(((p[0] + p[1] + p[2]) / 3).normalized()), 0.5f) << "face " << f;
  }
  for (int64_t i = 0; i < m.vertex_count(); ++i) {
    const Eigen::Vector3f p = Eigen::Map<const Eigen::Vector3f>(&m.positions[size_t(i) * 3]);
    const Eigen::Vector3f n = Eigen::Map<const Eigen::Vector3f>(&m.normals[size_t(i) * 3]);
    ASSERT_NEAR(n.norm(), 1.0f, 1e-4f);
    ASSERT_GT(n.dot(p.normalized()), 0.99f) << "vertex " << i;
    ASSERT_NEAR(p.norm(), r, 0.01f);
  }
}

TEST(MarchingCubes, TorusHasEulerCharacteristicZero) {
  const float R = 0.6f, a = 0.25f;
  ScalarFn torus = pointwise([=](float x, float y, float z) {
    const float q = std::sqrt(x * x + y * y) - R;
    return a - std::sqrt(q * q + z * z);
  });
  Mesh m = marching_cubes(torus, cube_grid(1.0, 72), sdf_options());
  const MeshTopology t = mesh_topology(m);
  EXPECT_TRUE(t.closed());
  EXPECT_EQ(t.euler_characteristic, 0);
  // Measured -0.07% (area) and -0.26% (volume).
  EXPECT_NEAR(mesh_area(m) / (4 * M_PI * M_PI * R * a), 1.0, 0.005);
  EXPECT_NEAR(mesh_signed_volume(m) / (2 * M_PI * M_PI * R * a * a), 1.0, 0.01);
}

TEST(MarchingCubes, TwoSpheresGiveTwoComponents) {
  ScalarFn two = pointwise([](float x, float y, float z) {
    const float d1 = std::sqrt((x - 0.45f) * (x - 0.45f) + y * y + z * z);
    const float d2 = std::sqrt((x + 0.45f) * (x + 0.45f) + y * y + z * z);
    return 0.3f - std::min(d1, d2);
  });
  Mesh m = marching_cubes(two, cube_grid(1.0, 48), sdf_options());
  const MeshTopology t = mesh_topology(m);
  EXPECT_TRUE(t.closed());
  EXPECT_EQ(t.euler_characteristic, 4);
}

TEST(MarchingCubes, SmallComponentsAreRemoved) {
  // A big sphere and a small one (a "floater").
  ScalarFn two = pointwise([](float x, float y, float z) {
    const float d1 = std::sqrt((x - 0.3f) * (x - 0.3f) + y * y + z * z);
    const float d2 = std::sqrt((x + 0.7f) * (x + 0.7f) + y * y + z * z);
    return std::max(0.5f - d1, 0.12f - d2);
  });
  Mesh m = marching_cubes(two, cube_grid(1.0, 48), sdf_options());
  const MeshComponents c = mesh_components(m);
  ASSERT_EQ(c.triangles.size(), 2u);
  EXPECT_GT(c.triangles[0], 10 * c.triangles[1]);  // largest first
  const Mesh before = m;
  EXPECT_EQ(remove_small_components(&m, c.triangles[1]), 0);  // nothing below the small one's size
  EXPECT_EQ(m.indices, before.indices);
  EXPECT_EQ(remove_small_components(&m, c.triangles[1] + 1), 1);
  EXPECT_EQ(m.triangle_count(), c.triangles[0]);
  const MeshTopology t = mesh_topology(m);
  EXPECT_TRUE(t.closed());
  EXPECT_EQ(t.euler_characteristic, 2);
  EXPECT_EQ(t.vertices, m.vertex_count());  // unused vertices dropped
  EXPECT_EQ(m.normals.size(), m.positions.size());
  for (int64_t i = 0; i < m.vertex_count(); ++i)
    ASSERT_GT(m.positions[size_t(i) * 3], -0.25f);  // the big sphere's side
}

TEST(MarchingCubes, EmptyFieldGivesEmptyMesh) {
  Mesh m =
      marching_cubes(pointwise([](float, float, float) { return 0.0f; }), cube_grid(1.0, 16), MarchingCubesOptions{});
  EXPECT_TRUE(m.empty());
  EXPECT_EQ(m.triangle_count(), 0);
}

TEST(MarchingCubes, BoundaryIsCappedOrLeftOpen) {
  // Everything inside: a closed box around the grid with the cap, nothing without.
  ScalarFn full = pointwise([](float, float, float) { return 1.0f; });
  MarchingCubesOptions o;
  o.iso = 0.5f;
  o.outside_value = 0.0f;
  Mesh capped = marching_cubes(full, cube_grid(1.0, 8), o);
  MeshTopology t = mesh_topology(capped);
  EXPECT_TRUE(t.closed());
  EXPECT_EQ(t.euler_characteristic, 2);
  // Caps at t = 0.5 between the last sample and the virtual layer: half a cell (h / 2) outside,
  // with the box edges chamfered (a prism of cross-section h^2 / 8 along each of the 12 edges).
  const double h = 2.0 / 7, side = 2.0 + h;
  EXPECT_NEAR(mesh_signed_volume(capped), side * side * side - 1.5 * side * h * h, 0.005 * side * side * side);
  o.close_boundary = false;
  EXPECT_TRUE(marching_cubes(full, cube_grid(1.0, 8), o).empty());

  // A sphere cut by the box: open without the cap, closed with it.
  MarchingCubesOptions s = sdf_options();
  Mesh cut_closed = marching_cubes(sphere(1.2f), cube_grid(1.0, 24), s);
  EXPECT_TRUE(mesh_topology(cut_closed).closed());
  s.close_boundary = false;
  Mesh cut_open = marching_cubes(sphere(1.2f), cube_grid(1.0, 24), s);
  const MeshTopology to = mesh_topology(cut_open);
  EXPECT_GT(to.boundary_edges, 0);
  EXPECT_EQ(to.non_manifold_edges, 0);
  EXPECT_EQ(to.misoriented_edges, 0);
}

TEST(MarchingCubes, RandomFieldsGiveClosedOrientedManifolds) {
  // Noise exercises every configuration, ambiguous faces included; the mesh must still close.
  std::set<int> configs;
  for (int seed = 0; seed < 6; ++seed) {
    const int n = 14;
    std::vector<float> vals(size_t(n * n * n));
    std::mt19937 rng{static_cast<uint32_t>(seed)};
    std::uniform_real_distribution<float> u(-1.0f, 1.0f);
    for (auto& v : vals) v = u(rng);
    GridSpec g;
    for (int a = 0; a < 3; ++a) g.n[a] = n;
    ScalarFn f = [&](const float* p, int64_t cnt, float* v) {
      for (int64_t i = 0; i < cnt; ++i) {
        const int x = int(std::lround(p[i * 3])), y = int(std::lround(p[i * 3 + 1])),
                  z = int(std::lround(p[i * 3 + 2]));
        v[i] = vals[size_t((z * n + y) * n + x)];
      }
    };
    for (int x = 0; x + 1 < n; ++x)
      for (int y = 0; y + 1 < n; ++y)
        for (int z = 0; z + 1 < n; ++z) {
          int c = 0;
          for (int k = 0; k < 8; ++k)
            if (vals[size_t(((z + (k >> 2 & 1)) * n + y + (k >> 1 & 1)) * n + x + (k & 1))] > 0) c |= 1 << k;
          configs.insert(c);
        }
    MarchingCubesOptions o = sdf_options();
    o.outside_value = -2.0f;
    Mesh m = marching_cubes(f, g, o);
    const MeshTopology t = mesh_topology(m);
    EXPECT_TRUE(t.closed()) << "seed " << seed << ": boundary " << t.boundary_edges << " non-manifold "
                            << t.non_manifold_edges << " misoriented " << t.misoriented_edges;
    EXPECT_EQ(t.degenerate_triangles, 0);
    EXPECT_GT(mesh_signed_volume(m), 0.0);
  }
  EXPECT_GT(configs.size(), 250u);  // nearly all 256 configurations were exercised
}

TEST(MarchingCubes, MaskedSamplesGiveTheSameMesh) {
  const float r = 0.5f;
  const GridSpec g = cube_grid(1.0, 32);
  Mesh full = marching_cubes(sphere(r), g, sdf_options());
  MarchingCubesOptions o = sdf_options();
  o.outside_value = -1.0f;
  // Only samples within 0.2 of the sphere matter here... but the values of left-out samples
  // become outside_value, so the mask must keep every sample whose value shapes the surface: all
  // samples inside plus their neighbours. Keep |p| < r + 2 cells.
  const double keep = r + 2 * g.spacing[0];
  o.slice_mask = [&](int k, uint8_t* mask) {
    const double z = g.origin[2] + k * g.spacing[2];
    for (int j = 0; j < g.n[1]; ++j)
      for (int i = 0; i < g.n[0]; ++i) {
        const double x = g.origin[0] + i * g.spacing[0], y = g.origin[1] + j * g.spacing[1];
        mask[j * g.n[0] + i] = std::sqrt(x * x + y * y + z * z) < keep;
      }
  };
  MarchingCubesStats st;
  Mesh masked = marching_cubes(sphere(r), g, o, &st);
  EXPECT_LT(st.samples_evaluated, 32 * 32 * 32 / 2);
  ASSERT_EQ(masked.vertex_count(), full.vertex_count());
  EXPECT_EQ(masked.indices, full.indices);
  EXPECT_EQ(masked.positions, full.positions);
}

TEST(MarchingCubes, SameMeshForAnyThreadCount) {
  const GridSpec g = cube_grid(1.0, 40);
  ThreadPool::set_global_threads(1);
  Mesh one = marching_cubes(sphere(0.55f), g, sdf_options());
  ThreadPool::set_global_threads(3);
  Mesh three = marching_cubes(sphere(0.55f), g, sdf_options());
  ThreadPool::set_global_threads(0);
  EXPECT_EQ(one.positions, three.positions);
  EXPECT_EQ(one.normals, three.normals);
  EXPECT_EQ(one.indices, three.indices);
}

// An exponential density (as a NeRF's) around a sphere: sigma = exp(k (r - |p|)), iso 1 on |p| = r.
// Linear interpolation of the grid samples puts vertices well outside the sphere (a sample inside
// is much larger than iso, one outside barely smaller); bisection on the field puts them on it.
TEST(MarchingCubes, BisectionPutsVerticesOnTheIsoSurfaceOfASteepField) {
  const float r = 0.6f, k = 60.0f;
  int64_t calls = 0;
  auto field = [&](const float* p, int64_t n, float* v) {
    calls += n;
    for (int64_t i = 0; i < n; ++i)
      v[i] = std::exp(k * (r - std::sqrt(p[i * 3] * p[i * 3] + p[i * 3 + 1] * p[i * 3 + 1] + p[i * 3 + 2] * p[i * 3 + 2])));
  };
  const GridSpec g = cube_grid(1.0, 24);
  const double h = g.spacing[0];
  auto worst = [&](const Mesh& m) {
    double e = 0;
    for (int64_t i = 0; i < m.vertex_count(); ++i)
      e = std::max(e, std::abs(double(Eigen::Map<const Eigen::Vector3f>(&m.positions[size_t(i) * 3]).norm()) - r));
    return e;
  };
  MarchingCubesOptions o;
  o.iso = 1.0f;
  o.outside_value = 0.0f;
  const Mesh linear = marching_cubes(field, g, o);
  calls = 0;
  MarchingCubesStats st0;
  marching_cubes(field, g, o, &st0);
  const int64_t grid_calls = calls;
  o.refine_steps = 6;
  calls = 0;
  MarchingCubesStats st;
  const Mesh refined = marching_cubes(field, g, o, &st);
  EXPECT_GT(worst(linear), 0.2 * h);
  EXPECT_LT(worst(refined), 0.01 * h);
  // The same topology, one field evaluation per vertex and step beyond the grid's.
  EXPECT_EQ(refined.indices, linear.indices);
  EXPECT_EQ(calls - grid_calls, 6 * refined.vertex_count());
  EXPECT_EQ(st.samples_evaluated, grid_calls);
  EXPECT_EQ(st.samples_refined, calls - grid_calls);
  for (int64_t i = 0; i < refined.vertex_count(); ++i) {
    const Eigen::Vector3f p = Eigen::Map<const Eigen::Vector3f>(&refined.positions[size_t(i) * 3]);
    const Eigen::Vector3f n = Eigen::Map<const Eigen::Vector3f>(&refined.normals[size_t(i) * 3]);
    ASSERT_GT(n.dot(p.normalized()), 0.7f) << "vertex " << i;  // outward (central differences of a steep field are rough)
  }
  // Deterministic across thread counts.
  ThreadPool::set_global_threads(1);
  const Mesh one = marching_cubes(field, g, o);
  ThreadPool::set_global_threads(3);
  const Mesh three = marching_cubes(field, g, o);
  ThreadPool::set_global_threads(0);
  EXPECT_EQ(one.positions, three.positions);
  EXPECT_EQ(one.positions, refined.positions);
}

TEST(MarchingCubes, GridCoversTheBoxWithCubicCells) {
  const double lo[3] = {0, 0, 0}, hi[3] = {2, 1, 0.5};
  GridSpec g = grid_for_box(lo, hi, 101);
  EXPECT_EQ(g.n[0], 101);
  EXPECT_EQ(g.n[1], 51);
  EXPECT_EQ(g.n[2], 26);
  for (int a = 0; a < 3; ++a) EXPECT_NEAR(g.origin[a] + (g.n[a] - 1) * g.spacing[a], hi[a], 1e-12);
  EXPECT_THROW(grid_for_box(lo, hi, 1), Error);
  const double bad[3] = {2, 1, 0};
  EXPECT_THROW(grid_for_box(lo, bad, 10), Error);
}

}  // namespace
