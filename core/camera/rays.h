#pragma once
// World-space rays from cameras, and ray/box intersection.
//
// A ray is r(t) = origin + t * direction with a unit-length direction, so t is a distance in
// world units (the same t the samplers and the volume renderer use).
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <limits>
#include <vector>

#include "core/camera/camera.h"

namespace pleno {

struct Ray {
  Eigen::Vector3f origin{0, 0, 0};      // world space
  Eigen::Vector3f direction{0, 0, -1};  // world space, unit length
};

// Rays of many pixels, structure of arrays.
struct RayBatch {
  std::vector<float> origins;     // [n, 3], world space
  std::vector<float> directions;  // [n, 3], world space, unit length

  int64_t size() const { return int64_t(origins.size() / 3); }
  void resize(int64_t n) {
    origins.resize(size_t(n) * 3);
    directions.resize(size_t(n) * 3);
  }
  Eigen::Map<const Eigen::Vector3f> origin(int64_t i) const {
    return Eigen::Map<const Eigen::Vector3f>(&origins[size_t(i) * 3]);
  }
  Eigen::Map<const Eigen::Vector3f> direction(int64_t i) const {
    return Eigen::Map<const Eigen::Vector3f>(&directions[size_t(i) * 3]);
  }
  void set(int64_t i, const Ray& r) {
    for (int c = 0; c < 3; ++c) {
      origins[size_t(i) * 3 + c] = r.origin[c];
      directions[size_t(i) * 3 + c] = r.direction[c];
    }
  }
  Ray ray(int64_t i) const { return Ray{origin(i), direction(i)}; }
};

// The ray through continuous pixel coordinates (px, py); pixel (i, j)'s centre is
// (i + 0.5, j + 0.5), row 0 at the top. c2w is OpenGL-convention (core/camera/camera.h). Computed in
// double, rounded to float at the end. The origin is the camera centre (no near offset).
Ray pixel_ray(const Intrinsics& intr, const Pose& c2w, double px, double py);
inline Ray pixel_center_ray(const Intrinsics& intr, const Pose& c2w, int i, int j) {
  return pixel_ray(intr, c2w, i + 0.5, j + 0.5);
}

// Rays through every pixel centre, row-major (index y * width + x). Parallel, deterministic.
RayBatch image_rays(const Intrinsics& intr, const Pose& c2w);

// Projects a world point into the image (continuous pixel coordinates). False when it has no
// image (behind the camera).
bool world_to_pixel(const Intrinsics& intr, const Pose& c2w, const Eigen::Vector3d& p_world, Eigen::Vector2d* pixel);

// A parameter interval [t_near, t_far] along a ray. Empty when !(t_near < t_far): a miss, or a
// zero-length touch (grazing an edge or a corner). An empty interval's values are meaningless
// but never NaN.
struct RayInterval {
  float t_near = 0, t_far = 0;
  bool empty() const { return !(t_near < t_far); }
  float length() const { return empty() ? 0.0f : t_far - t_near; }
};

// Slab intersection of a ray with an axis-aligned box, clamped to [near, far].
// Robust by construction:
// - a zero direction component (either sign of zero) makes that slab all of R when the origin is
//   strictly inside it and empty otherwise; no 0 * inf is ever formed;
// - the slab test divides (bound - o) / d instead of multiplying by 1 / d, so a tiny d gives a
//   huge but ordered t, never NaN;
// - the box is treated as open: a ray lying in a face plane misses, and a ray grazing an edge or a
//   corner gets a zero-length (empty) interval, so no density is ever integrated outside the
//   box's interior.
// Inputs must be finite (asserted in debug builds). A camera inside the box gets t_near = near.
RayInterval intersect_aabb(const Eigen::Vector3f& origin, const Eigen::Vector3f& direction,
                           const Eigen::AlignedBox3f& box, float near = 0.0f,
                           float far = std::numeric_limits<float>::infinity());

// intersect_aabb for every ray of a batch, in parallel. out: [n].
std::vector<RayInterval> intersect_aabb(const RayBatch& rays, const Eigen::AlignedBox3f& box, float near = 0.0f,
                                        float far = std::numeric_limits<float>::infinity());

}  // namespace pleno
