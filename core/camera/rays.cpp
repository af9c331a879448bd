#include "core/camera/rays.h"

#include <algorithm>
#include <cassert>
#include <cmath>

#include "core/util/thread_pool.h"

namespace pleno {

Ray pixel_ray(const Intrinsics& intr, const Pose& c2w, double px, double py) {
  const Eigen::Vector3d d_cam = pixel_to_camera_direction(intr, Eigen::Vector2d(px, py));  // OpenGL camera axes
  const Eigen::Vector3d d_world = (c2w.block<3, 3>(0, 0) * d_cam).normalized();
  Ray r;
  r.origin = c2w.col(3).cast<float>();
  r.direction = d_world.cast<float>();
  // Renormalise in float: the rounded vector can be 1 ulp off unit length.
  r.direction /= r.direction.norm();
  return r;
}

RayBatch image_rays(const Intrinsics& intr, const Pose& c2w) {
  RayBatch batch;
  const int64_t n = int64_t(intr.width) * intr.height;
  batch.resize(n);
  ThreadPool::global().parallel_for(
      n,
      [&](int64_t b, int64_t e, int) {
        for (int64_t i = b; i < e; ++i) {
          const int x = int(i % intr.width), y = int(i / intr.width);
          batch.set(i, pixel_center_ray(intr, c2w, x, y));
        }
      },
      256);
  return batch;
}

bool world_to_pixel(const Intrinsics& intr, const Pose& c2w, const Eigen::Vector3d& p_world, Eigen::Vector2d* pixel) {
  const Eigen::Matrix3d r = c2w.block<3, 3>(0, 0);
  const Eigen::Vector3d p_gl = r.transpose() * (p_world - c2w.col(3));
  const Eigen::Vector3d p_cv(p_gl.x(), -p_gl.y(), -p_gl.z());
  return camera_to_pixel_opencv(intr, p_cv, pixel);
}

RayInterval intersect_aabb(const Eigen::Vector3f& o, const Eigen::Vector3f& d, const Eigen::AlignedBox3f& box,
                           float near, float far) {
  assert(o.allFinite() && d.allFinite());
  constexpr float kInf = std::numeric_limits<float>::infinity();
  float t_near = near, t_far = far;
  for (int a = 0; a < 3; ++a) {
    const float lo = box.min()[a], hi = box.max()[a];
    if (d[a] == 0.0f) {
      // Parallel to this slab: inside it for every t, or never (face planes count as outside).
      if (!(o[a] > lo && o[a] < hi)) return RayInterval{kInf, -kInf};
      continue;
    }
    float t0 = (lo - o[a]) / d[a];
    float t1 = (hi - o[a]) / d[a];
    if (t0 > t1) std::swap(t0, t1);
    // Explicit comparisons (not fmax/fmin): both operands are non-NaN here.
    if (t0 > t_near) t_near = t0;
    if (t1 < t_far) t_far = t1;
  }
  return RayInterval{t_near, t_far};
}

std::vector<RayInterval> intersect_aabb(const RayBatch& rays, const Eigen::AlignedBox3f& box, float near, float far) {
  std::vector<RayInterval> out(size_t(rays.size()));
  ThreadPool::global().parallel_for(
      rays.size(),
      [&](int64_t b, int64_t e, int) {
        for (int64_t i = b; i < e; ++i)
          out[size_t(i)] = intersect_aabb(rays.origin(i), rays.direction(i), box, near, far);
      },
      1024);
  return out;
}

}  // namespace pleno
