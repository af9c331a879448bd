#pragma once
// A trained (or training) radiance field with everything needed to render it: the field
// network and its parameters, the occupancy grid that says where to sample, and the scene box
// that maps world space onto the field's [0, 1]^3.
#include <Eigen/Geometry>
#include <memory>
#include <nlohmann/json.hpp>
#include <vector>

#include "core/camera.h"
#include "core/field.h"
#include "core/image.h"
#include "core/occupancy_grid.h"

namespace pleno {

struct RenderOptions {
  Eigen::Vector3f background{1.0f, 1.0f, 1.0f};
  float transmittance_stop = 1e-4f;  // early ray termination
  int max_samples_per_ray = 1024;
  int rays_per_batch = 1 << 14;      // rays marched and evaluated together
};

struct RenderedImage {
  ImageF rgb;                  // [h, w, 3], composited on the background
  std::vector<float> opacity;  // [h * w]
  std::vector<float> depth;    // [h * w], mean hit distance (composited depth / opacity); +inf where opacity is 0
  std::vector<float> samples;  // [h * w], field evaluations spent on each pixel
};

// Samples of many rays marched through the occupancy grid, packed per ray (CSR).
struct MarchedRays {
  std::vector<int64_t> offsets{0};  // [n_rays + 1]
  std::vector<float> t0, t1;        // [n_samples], world t of each segment

  int64_t n_rays() const { return int64_t(offsets.size()) - 1; }
  int64_t n_samples() const { return offsets.back(); }
  int count(int64_t ray) const { return int(offsets[size_t(ray) + 1] - offsets[size_t(ray)]); }
  // Keeps the first n rays.
  void truncate(int64_t n);
};

class NerfModel {
 public:
  // occupancy_cascades > 1 (scenes whose box is 2^(cascades-1) times their content, see
  // OccupancyGrid): the fine step covers the inner cube and rays cone-step outside it.
  NerfModel(const nlohmann::json& field_config, const Eigen::AlignedBox3d& aabb, int occupancy_resolution = 128,
            int occupancy_cascades = 1);
  NerfModel(const NerfModel& other);

  const Field& field() const { return *m_field; }
  const Eigen::AlignedBox3d& aabb() const { return m_aabb; }
  std::vector<float>& params() { return m_params; }
  const std::vector<float>& params() const { return m_params; }
  OccupancyGrid& grid() { return m_grid; }
  const OccupancyGrid& grid() const { return m_grid; }

  // Marching step in world units: sqrt(3) / 1024 of the box's largest side (instant-ngp).
  float step_size() const { return m_step; }
  // Cone-stepping angle (step / distance) outside the inner cascade: 1/256 with cascades, else 0.
  float cone() const { return m_cone; }
  // World point -> field box [0, 1]^3.
  Eigen::Vector3f to_unit(const Eigen::Vector3f& p) const;

  // Marches one ray through the occupancy grid: writes (t0, t1) pairs and returns their count.
  int march(const Eigen::Vector3f& origin, const Eigen::Vector3f& dir, float near, float jitter, int max_samples,
            float* t_out) const;

  // Marches n rays (world origins, unit directions; jitter in [0, 1) per ray, or null for the
  // segment midpoints) in parallel. Memory grows with the samples found, not n * max_samples.
  MarchedRays march_rays(const Eigen::Vector3f* origins, const Eigen::Vector3f* dirs, const float* jitter, int64_t n,
                         float near, int max_samples) const;
  // Field inputs of every marched sample: box positions [n_samples, 3] (segment midpoints) and
  // directions [n_samples, 3].
  void sample_inputs(const MarchedRays& marched, const Eigen::Vector3f* origins, const Eigen::Vector3f* dirs,
                     std::vector<float>* pos, std::vector<float>* sample_dirs) const;

  RenderedImage render(const Intrinsics& intr, const Pose& c2w, const RenderOptions& opts = {}) const;

  // Density at world points (for slices, meshing, the grid update).
  void density_world(const float* pos_world, int64_t n, float* sigma) const;
  // Refreshes the occupancy grid from the field.
  void update_grid(uint64_t seed, float decay, float fraction);

 private:
  std::unique_ptr<Field> m_field;
  Eigen::AlignedBox3d m_aabb;
  Eigen::AlignedBox3f m_box;
  Eigen::Vector3f m_min, m_inv_size;
  float m_step;
  float m_cone = 0.0f;
  std::vector<float> m_params;
  OccupancyGrid m_grid;
};

}  // namespace pleno
