#pragma once
// Taking geometry out of a trained field: a coloured triangle mesh by marching cubes over its
// density, or a coloured point cloud from the depth of rendered views.
#include <Eigen/Geometry>
#include <cstdint>
#include <vector>

#include "core/data/dataset.h"
#include "core/mesh/marching_cubes.h"
#include "core/mesh/mesh.h"
#include "core/nerf/nerf_model.h"

namespace pleno {

// The default iso-density: sigma such that one instant-ngp marching step
// (NerfModel::reference_step_size, sqrt(3)/1024 of the inner cube's side, whatever the model's own
// march_steps) has optical depth kDefaultStepOpticalDepth, i.e. a step
// there absorbs ~5% of the light: ten times the occupancy grid's "worth sampling" level (1%), so
// the surface sits where the field is clearly opaque, not in its faint haze, yet well before a
// thin shell (a few steps thick) saturates.
constexpr float kDefaultStepOpticalDepth = 0.05f;
float default_mesh_threshold(const NerfModel& model);

struct MeshExportOptions {
  int resolution = 256;     // samples along the longest side of the box
  float threshold = 0;      // iso-density sigma, per world unit; <= 0: default_mesh_threshold
  // Bisection steps on the field per vertex (MarchingCubesOptions::refine_steps): the density
  // grows exponentially into a surface, so the two samples' linear interpolation puts vertices
  // outside it. 4 halvings: +0.33 dB for a lego_half bake (27.28 against 26.95 dB, 3,000-step
  // field, bench/RESULTS.md) for one density query per vertex and step.
  int refine_steps = 4;
  Eigen::AlignedBox3d box;  // world box to mesh; empty: the model's scene box
  // Evaluate the field only near cells the occupancy grid marks occupied (dilated by one cell);
  // elsewhere the density is taken as 0.
  bool skip_empty = true;
  bool colours = true;
  // Field evaluations per vertex colour along the inward normal, spread over 4 cells across the
  // vertex; 1: the colour at the vertex itself.
  // 4 samples: measured on the built-in scene, colour error 0.110 (mean absolute, sRGB) against its
  // exact shading, as 8 or 16 samples, and 0.116 for 1 sample; 8 take 1.8x as long.
  int colour_samples = 4;
};

struct MeshExportStats {
  MarchingCubesStats mc;
  float threshold = 0;
  int grid[3] = {0, 0, 0};
  double seconds_colour = 0;
};

// Marching cubes over the density in options.box (clipped to the scene box); closed at the box
// faces. Normals from the density gradient (pointing out); colours (sRGB, as the field) from a
// short ray along the inward normal through the surface: the colour a camera outside would see.
// Throws pleno::Error when the box does not overlap the scene box or the resolution is outside
// [2, 4096].
Mesh export_mesh(const NerfModel& model, const MeshExportOptions& options, MeshExportStats* stats = nullptr);

struct PointCloudOptions {
  int max_points = 1000000;  // uniform random subsample (deterministic for a seed) above this
  float min_opacity = 0.5f;  // pixels less opaque than this give no point
  Eigen::AlignedBox3d box;   // keep points inside (empty: everything)
  uint64_t seed = 1;
  bool normals = true;  // from the density gradient at each point
};

struct PointCloudStats {
  int views = 0;
  int64_t pixels = 0, candidates = 0;  // rendered pixels, those opaque enough and inside the box
  double seconds_render = 0;
};

// One point per opaque pixel of each view at its rendered depth, coloured with the rendered colour
// (unpremultiplied by the opacity, i.e. without the background).
Mesh export_point_cloud(const NerfModel& model, const std::vector<View>& views, const PointCloudOptions& options,
                        PointCloudStats* stats = nullptr);

}  // namespace pleno
