// Rays from cameras and the ray/AABB slab test, including the degenerate cases of the stiff
// suite (case 12: face planes, grazing edges, tiny negative components; case 13: camera inside).
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>

#include "core/camera/rays.h"

namespace pleno {
namespace {

constexpr float kInf = std::numeric_limits<float>::infinity();
const Eigen::AlignedBox3f kUnitBox(Eigen::Vector3f(-1, -1, -1), Eigen::Vector3f(1, 1, 1));

Pose look_pose(const Eigen::Vector3d& eye) {
  // OpenGL camera at `eye` looking at the origin, +y up.
  Eigen::Vector3d fwd = (-eye).normalized();
  Eigen::Vector3d right = fwd.cross(Eigen::Vector3d::UnitY()).normalized();
  Eigen::Vector3d up = right.cross(fwd);
  Pose p;
  p.col(0) = right;
  p.col(1) = up;
  p.col(2) = -fwd;
  p.col(3) = eye;
  return p;
}

bool finite_interval(const RayInterval& r) {
  return !std::isnan(r.t_near) && !std::isnan(r.t_far);
}

TEST(Rays, PixelRaysAreUnitLengthAndRoundTripThroughProjection) {
  Intrinsics in;
  in.width = 64;
  in.height = 48;
  in.fx = in.fy = 60;
  in.cx = 32;
  in.cy = 24;
  in.model = CameraModel::kOpenCV;
  in.distortion = {-0.1, 0.01, 0, 0, 1e-3, 0};
  Pose c2w = look_pose({1, 2, 3});
  RayBatch rays = image_rays(in, c2w);
  ASSERT_EQ(rays.size(), 64 * 48);
  for (int64_t i = 0; i < rays.size(); ++i) {
    EXPECT_NEAR(rays.direction(i).norm(), 1.0f, 2e-7f);
    Eigen::Vector3d p = rays.origin(i).cast<double>() + 2.5 * rays.direction(i).cast<double>();
    Eigen::Vector2d px;
    ASSERT_TRUE(world_to_pixel(in, c2w, p, &px));
    EXPECT_NEAR(px.x(), double(i % 64) + 0.5, 1e-3);  // pixel centres at +0.5 (float rounding of the ray)
    EXPECT_NEAR(px.y(), double(i / 64) + 0.5, 1e-3);
  }
}

TEST(Rays, OpenCvAndOpenGlPosesGiveTheSameWorldRay) {
  Intrinsics in;
  in.width = in.height = 10;
  in.fx = in.fy = 8;
  in.cx = in.cy = 5;
  Pose gl = look_pose({0.5, -1, 4});
  Pose cv = opencv_to_opengl(gl);  // the same camera as an OpenCV pose
  Ray a = pixel_ray(in, gl, 2.5, 7.5);
  Ray b = pixel_ray(in, to_opengl(cv, PoseConvention::kOpenCV), 2.5, 7.5);
  EXPECT_TRUE(a.direction.isApprox(b.direction));
  // Row 0 is the top: a pixel in the lower half looks below the optical axis.
  Ray centre = pixel_ray(in, gl, 5, 5);
  Eigen::Vector3f up = gl.col(1).cast<float>();
  EXPECT_LT(a.direction.dot(up), centre.direction.dot(up));
}

TEST(Rays, AabbBasicHitAndMiss) {
  RayInterval r = intersect_aabb({-3, 0, 0}, {1, 0, 0}, kUnitBox);
  EXPECT_FLOAT_EQ(r.t_near, 2);
  EXPECT_FLOAT_EQ(r.t_far, 4);
  EXPECT_FALSE(r.empty());
  RayInterval m = intersect_aabb({-3, 2, 0}, {1, 0, 0}, kUnitBox);
  EXPECT_TRUE(m.empty());
  EXPECT_TRUE(finite_interval(m));
  // Pointing away: the box is behind (t < near).
  RayInterval b = intersect_aabb({-3, 0, 0}, {-1, 0, 0}, kUnitBox);
  EXPECT_TRUE(b.empty());
}

TEST(Rays, AabbSignedZeroDirections) {
  for (float z : {0.0f, -0.0f}) {
    RayInterval r = intersect_aabb({-3, 0.5f, 0.25f}, {1, z, z}, kUnitBox);
    EXPECT_FLOAT_EQ(r.t_near, 2);
    EXPECT_FLOAT_EQ(r.t_far, 4);
    RayInterval m = intersect_aabb({-3, 1.5f, 0}, {1, z, z}, kUnitBox);
    EXPECT_TRUE(m.empty());
    EXPECT_TRUE(finite_interval(m));
  }
}

// Stiff case 12a: a ray lying in a face plane misses (the box is open).
TEST(Rays, Stiff12RayInFacePlaneMisses) {
  for (float y : {-1.0f, 1.0f}) {
    RayInterval r = intersect_aabb({-3, y, 0}, {1, 0, 0}, kUnitBox);
    EXPECT_TRUE(r.empty());
    EXPECT_TRUE(finite_interval(r));
    RayInterval r2 = intersect_aabb({-3, y, 0}, {1, -0.0f, 0}, kUnitBox);
    EXPECT_TRUE(r2.empty());
    EXPECT_TRUE(finite_interval(r2));
  }
}

// Stiff case 12b: grazing an edge/corner gives a zero-length (empty) interval.
TEST(Rays, Stiff12GrazingEdgeIsZeroLength) {
  const Eigen::Vector3f d = Eigen::Vector3f(1, -1, 0).normalized();
  RayInterval r = intersect_aabb({-2, 0, 0}, d, kUnitBox);  // touches the edge x = -1, y = -1
  EXPECT_TRUE(finite_interval(r));
  EXPECT_TRUE(r.empty());
  EXPECT_NEAR(r.t_near, std::sqrt(2.0f), 1e-6f);
  EXPECT_EQ(r.length(), 0.0f);
  // Through a corner along the diagonal x = y = -z: touches (-1, -1, 1) only.
  const Eigen::Vector3f o(-2, -2, 2);
  RayInterval c = intersect_aabb(o, Eigen::Vector3f(1, 0, -1).normalized(), kUnitBox);  // in plane y = -2: misses
  EXPECT_TRUE(finite_interval(c));
  EXPECT_TRUE(c.empty());
  RayInterval corner =
      intersect_aabb({-2, -2, 2}, Eigen::Vector3f(1, 1, -1).normalized(), kUnitBox);  // through (-1,-1,1) then inside
  EXPECT_TRUE(finite_interval(corner));
  EXPECT_FALSE(corner.empty());  // the body diagonal enters the interior
  RayInterval touch =
      intersect_aabb({-2, -2, 0}, Eigen::Vector3f(1, 1, 0).normalized(), kUnitBox);  // diagonal in z = 0 enters too
  EXPECT_FALSE(touch.empty());
  RayInterval graze_corner =
      intersect_aabb({-2, 0, 2}, Eigen::Vector3f(1, -1, -1).normalized(), kUnitBox);  // touches (-1,-1,1) only
  EXPECT_TRUE(finite_interval(graze_corner));
  EXPECT_TRUE(graze_corner.empty());
}

// Stiff case 12c: in a face plane with a -1e-6 component pointing out of the box: a miss;
// pointing in: a genuine (thin) hit. Also a denormal component, where 1/d would overflow.
TEST(Rays, Stiff12TinyDirectionComponents) {
  Eigen::Vector3f d(1, -1e-6f, 0);
  d.normalize();
  RayInterval out = intersect_aabb({-3, -1, 0}, d, kUnitBox);
  EXPECT_TRUE(out.empty());
  EXPECT_TRUE(finite_interval(out));
  Eigen::Vector3f din(1, 1e-6f, 0);
  din.normalize();
  RayInterval in = intersect_aabb({-3, -1, 0}, din, kUnitBox);
  EXPECT_TRUE(finite_interval(in));
  EXPECT_FALSE(in.empty());
  EXPECT_NEAR(in.t_near, 2.0f, 1e-5f);
  for (float tiny : {1e-45f, -1e-45f, 1e-40f}) {
    RayInterval t = intersect_aabb({-3, -1, 0}, {1, tiny, 0}, kUnitBox);  // origin in the face plane y = -1
    EXPECT_TRUE(finite_interval(t));
    RayInterval t2 = intersect_aabb({-3, 0, 0}, {1, tiny, 0}, kUnitBox);  // origin inside the y slab
    EXPECT_TRUE(finite_interval(t2));
    EXPECT_FLOAT_EQ(t2.t_near, 2);
    EXPECT_FLOAT_EQ(t2.t_far, 4);
  }
}

// Stiff case 13 (geometry half): a camera inside the box starts at max(near, 0).
TEST(Rays, Stiff13CameraInsideStartsAtNear) {
  RayInterval r = intersect_aabb({0.25f, 0, 0}, {1, 0, 0}, kUnitBox);
  EXPECT_FLOAT_EQ(r.t_near, 0);
  EXPECT_FLOAT_EQ(r.t_far, 0.75f);
  RayInterval n = intersect_aabb({0.25f, 0, 0}, {1, 0, 0}, kUnitBox, 0.1f);
  EXPECT_FLOAT_EQ(n.t_near, 0.1f);
  RayInterval f = intersect_aabb({0.25f, 0, 0}, {1, 0, 0}, kUnitBox, 0.0f, 0.5f);
  EXPECT_FLOAT_EQ(f.t_far, 0.5f);
}

TEST(Rays, RandomRaysNeverNaN) {
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<float> u(-2, 2);
  std::uniform_int_distribution<int> pick(0, 4);
  for (int i = 0; i < 100000; ++i) {
    // Snap components to box planes and zeros to hit the degenerate paths often.
    Eigen::Vector3f o, d;
    for (int a = 0; a < 3; ++a) {
      int k = pick(rng);
      o[a] = k == 0 ? -1.0f : k == 1 ? 1.0f : u(rng);
      int m = pick(rng);
      d[a] = m == 0 ? 0.0f : m == 1 ? -0.0f : u(rng);
    }
    if (d.norm() == 0) continue;
    d.normalize();
    RayInterval r = intersect_aabb(o, d, kUnitBox);
    ASSERT_TRUE(finite_interval(r));
    if (!r.empty()) {
      Eigen::Vector3f mid = o + 0.5f * (r.t_near + r.t_far) * d;
      EXPECT_TRUE(kUnitBox.exteriorDistance(mid) < 1e-5f);
      EXPECT_GE(r.t_near, 0.0f);
    }
  }
  (void)kInf;
}

}  // namespace
}  // namespace pleno
