#pragma once
// "Look inside" computations on a model: the field along one ray, the radiance lobe at a point
// and an axis-aligned density slice. Pure functions of a model; the viewer runs them on its
// render thread (they use the global thread pool through the field).
#include <Eigen/Core>
#include <vector>

#include "core/camera/camera.h"
#include "core/nerf/nerf_model.h"

namespace pleno {

// The field sampled uniformly along a ray inside the scene box (the occupancy grid is ignored
// on purpose: the plot shows what the field holds, also where the grid skips).
struct RayProfile {
  bool valid = false;
  Eigen::Vector3f origin{0, 0, 0}, direction{0, 0, -1};  // world, unit direction
  std::vector<float> t;              // [n] sample distances, world units
  std::vector<float> sigma;          // [n] density, per world unit
  std::vector<float> transmittance;  // [n] T before each sample
  std::vector<float> weight;         // [n] T * alpha
  std::vector<Eigen::Vector3f> rgb;  // [n] colour at each sample
  float expected_depth = 0;          // sum w t / sum w; meaningful when opacity > 0
  float opacity = 0;                 // sum w
  Eigen::Vector3f point{0, 0, 0};    // origin + expected_depth * direction, world
};
RayProfile probe_ray(const NerfModel& model, const Eigen::Vector3f& origin, const Eigen::Vector3f& direction,
                     int samples = 384);

// Colour leaving `point` towards every direction omega: pixel (i, j) of a width x (width / 2)
// lat-long map is omega with polar angle theta = (j + 0.5) / h * pi from world +z and azimuth
// phi = (i + 0.5) / w * 2 pi from +x. The field is asked with view direction -omega (a camera
// at point + omega looks back along -omega).
struct RadianceLobe {
  bool valid = false;
  Eigen::Vector3f point{0, 0, 0};  // world
  int width = 0, height = 0;
  std::vector<float> rgb;          // [height, width, 3]
  float sigma = 0;                 // density at the point
};
RadianceLobe probe_lobe(const NerfModel& model, const Eigen::Vector3f& point, int width = 64);
Eigen::Vector3f lobe_direction(int i, int j, int width, int height);

// Density on an axis-aligned plane across the scene box: axis 0/1/2 is the plane normal, offset
// in [0, 1] its position across the box. Pixel (i, j): i runs along the first remaining axis,
// j along the second (top row = highest coordinate).
struct DensitySlice {
  bool valid = false;
  int axis = 2;
  float offset = 0.5f;
  int width = 0, height = 0;
  std::vector<float> sigma;  // [height * width]
  float max_sigma = 0;
};
DensitySlice probe_slice(const NerfModel& model, int axis, float offset, int resolution = 160);
// World position of slice pixel centre (i, j) (also the slice quad's corners with i, j at the edges).
Eigen::Vector3f slice_point(const Eigen::AlignedBox3d& box, int axis, float offset, float u, float v);

// Occupied cells of the occupancy grid, max-pooled to at most `max_res`^3, as world-space cell
// centres and the pooled cell size.
struct OccupancyPoints {
  std::vector<float> xyz;  // [n, 3] world
  float cell_size = 0;     // world units
};
OccupancyPoints occupancy_points(const NerfModel& model, int max_res = 64);

// Surface normals from the density gradient, one rule for the viewer's normals mode,
// `pleno render --modes normals` and the point-cloud export (so they agree):
// n = -grad sigma / |grad sigma| by central differences with a step of kNormalStepMarches marching
// steps (wide enough to average the hash grid's finest cells), and only for pixels at least
// kNormalMinOpacity opaque with a finite depth.
inline constexpr float kNormalStepMarches = 4.0f;
inline constexpr float kNormalMinOpacity = 0.5f;

// Whether a pixel of this opacity and expected depth gets a normal.
bool has_surface_normal(float opacity, float depth);

// points [n, 3] world -> normals [n, 3], unit, zero where the gradient vanishes or is not finite.
void density_normals(const NerfModel& model, const float* points, int64_t n, float* normals);

// Normals of rows [y0, y1) of a width-wide image through the pixel-centre rays of intr and c2w, at
// each pixel's expected-depth point, turned to face the camera; zero where has_surface_normal is
// false. Pixel i = y * width + x reads opacity[i * opacity_stride], depth[i * depth_stride] and
// writes normals[i * 3 .. i * 3 + 2].
void pixel_normals(const NerfModel& model, const Intrinsics& intr, const Pose& c2w, int y0, int y1,
                   const float* opacity, int opacity_stride, const float* depth, int depth_stride, float* normals);

}  // namespace pleno
