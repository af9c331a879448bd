// Quadric edge-collapse simplification (core/mesh/mesh_simplify.h) on marched analytic surfaces:
// a torus (genus 1, so the link condition matters) stays closed with its genus, its triangles face
// outwards and lie on the torus; the result is the same for any thread count; the budget and
// max_error are honoured; a target no closed mesh can reach stops without breaking the mesh.
// (The sphere and the triangle weights are tested with the bake, tests/core/export/test_bake.cpp.)
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>

#include "core/mesh/marching_cubes.h"
#include "core/mesh/mesh_simplify.h"
#include "core/util/thread_pool.h"

namespace {

using namespace pleno;

constexpr double kR = 0.5, kr = 0.2;  // torus about z: ring radius, tube radius

// Signed distance to the torus, positive inside.
double torus_inside(const Eigen::Vector3d& p) {
  const double ring = std::sqrt(p.x() * p.x() + p.y() * p.y()) - kR;
  return kr - std::sqrt(ring * ring + p.z() * p.z());
}

Mesh marched_torus(int resolution) {
  const double lo[3] = {-1, -1, -1}, hi[3] = {1, 1, 1};
  return marching_cubes(
      [](const float* p, int64_t n, float* v) {
        for (int64_t i = 0; i < n; ++i) v[i] = float(torus_inside(Eigen::Vector3f(p[i * 3], p[i * 3 + 1], p[i * 3 + 2]).cast<double>()));
      },
      grid_for_box(lo, hi, resolution));
}

Eigen::Vector3d vertex(const Mesh& m, uint32_t i) {
  return Eigen::Vector3d(m.positions[size_t(i) * 3], m.positions[size_t(i) * 3 + 1], m.positions[size_t(i) * 3 + 2]);
}

TEST(MeshSimplify, TorusStaysClosedFacingOutwardsOnTheSurface) {
  const Mesh m = marched_torus(80);
  ASSERT_GT(m.triangle_count(), 15000);
  ASSERT_TRUE(mesh_topology(m).closed());
  SimplifyOptions o;
  o.target_triangles = 1500;
  SimplifyStats st;
  const Mesh s = simplify_mesh(m, o, &st);
  EXPECT_LE(s.triangle_count(), 1500);
  EXPECT_GE(s.triangle_count(), 1490);  // each collapse of a closed mesh removes two triangles
  EXPECT_EQ(st.triangles_out, s.triangle_count());
  EXPECT_EQ(st.collapses, (m.triangle_count() - s.triangle_count()) / 2);
  const MeshTopology topo = mesh_topology(s);
  EXPECT_TRUE(topo.closed()) << topo.boundary_edges << " boundary, " << topo.non_manifold_edges << " non-manifold, "
                             << topo.misoriented_edges << " misoriented";
  EXPECT_EQ(topo.euler_characteristic, 0);  // still one handle
  EXPECT_EQ(topo.degenerate_triangles, 0);
  // Every triangle faces away from the tube's core circle (no flips) and every vertex lies near
  // the torus (the marched mesh itself is within ~1% of the tube radius of it).
  double worst = 0;
  int64_t inward = 0;
  for (int64_t t = 0; t < s.triangle_count(); ++t) {
    const uint32_t* f = &s.indices[size_t(t) * 3];
    const Eigen::Vector3d a = vertex(s, f[0]), b = vertex(s, f[1]), c = vertex(s, f[2]);
    const Eigen::Vector3d centre = (a + b + c) / 3;
    Eigen::Vector3d core(centre.x(), centre.y(), 0);
    core = kR * core.normalized();
    if ((b - a).cross(c - a).dot(centre - core) <= 0) ++inward;
  }
  for (int64_t i = 0; i < s.vertex_count(); ++i) worst = std::max(worst, std::abs(torus_inside(vertex(s, uint32_t(i)))));
  EXPECT_EQ(inward, 0);
  std::printf("torus: %lld -> %lld triangles in %d passes, %lld refused; worst distance %.5f\n",
              (long long)m.triangle_count(), (long long)s.triangle_count(), st.passes, (long long)st.refused, worst);
  EXPECT_LT(worst, 0.1 * kr);
  EXPECT_GT(st.passes, 1);
  // Normals recomputed since the input had them.
  EXPECT_EQ(s.normals.size(), s.positions.size());
}

TEST(MeshSimplify, TheThreadCountDoesNotChangeTheResult) {
  const Mesh m = marched_torus(64);
  // 400: the last passes run on fewer triangles than two threads' shares of the edge listing
  // (256 each), so some threads get no share of a pass after having had one.
  for (const int64_t target : {int64_t(2000), int64_t(400)}) {
    SimplifyOptions o;
    o.target_triangles = target;
    // Weights make the costs uneven, so that ties and orderings are exercised as well.
    o.triangle_weights.resize(size_t(m.triangle_count()));
    for (int64_t t = 0; t < m.triangle_count(); ++t) o.triangle_weights[size_t(t)] = t % 3 == 0 ? 0.1f : 1.0f;
    Mesh first;
    SimplifyStats first_st;
    for (int threads : {1, 2, 3, 5}) {
      ThreadPool pool(threads);
      o.pool = &pool;
      SimplifyStats st;
      const Mesh s = simplify_mesh(m, o, &st);
      if (threads == 1) {
        first = s;
        first_st = st;
        EXPECT_LE(first.triangle_count(), target);
        continue;
      }
      EXPECT_EQ(s.indices, first.indices) << threads << " threads, target " << target;
      EXPECT_EQ(s.positions, first.positions) << threads << " threads, target " << target;
      EXPECT_EQ(st.refused, first_st.refused) << threads << " threads, target " << target;
      EXPECT_EQ(st.passes, first_st.passes) << threads << " threads, target " << target;
    }
  }
}

TEST(MeshSimplify, MaxErrorStopsTheCollapsesEarly) {
  const Mesh m = marched_torus(48);
  SimplifyOptions o;
  o.target_triangles = 100;
  SimplifyStats free_run, bounded;
  const Mesh all = simplify_mesh(m, o, &free_run);
  o.max_error = free_run.max_error * 1e-3;
  const Mesh some = simplify_mesh(m, o, &bounded);
  EXPECT_LE(bounded.max_error, o.max_error);
  EXPECT_GT(some.triangle_count(), 4 * all.triangle_count());
  EXPECT_LT(some.triangle_count(), m.triangle_count());  // the flat-ish collapses still happen
  EXPECT_TRUE(mesh_topology(some).closed());
}

TEST(MeshSimplify, AnUnreachableTargetStopsWithAClosedMesh) {
  // An octahedron asked for one triangle: no closed mesh has fewer than four, and the link
  // condition refuses what would go below; the passes must end there rather than loop.
  Mesh m;
  m.positions = {1, 0, 0, -1, 0, 0, 0, 1, 0, 0, -1, 0, 0, 0, 1, 0, 0, -1};
  m.indices = {0, 2, 4, 2, 1, 4, 1, 3, 4, 3, 0, 4, 2, 0, 5, 1, 2, 5, 3, 1, 5, 0, 3, 5};
  ASSERT_TRUE(mesh_topology(m).closed());
  SimplifyOptions o;
  o.target_triangles = 1;
  SimplifyStats st;
  const Mesh s = simplify_mesh(m, o, &st);
  EXPECT_GE(s.triangle_count(), 4);
  EXPECT_LT(s.triangle_count(), 8);
  EXPECT_TRUE(mesh_topology(s).closed());
  EXPECT_EQ(mesh_topology(s).euler_characteristic, 2);
  EXPECT_GT(st.refused, 0);
}

}  // namespace
