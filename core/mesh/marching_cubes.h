#pragma once
// Marching cubes over a scalar field sampled on a regular grid, one z-slice at a time, so memory
// grows with a slice (resolution^2) and the output, not resolution^3.
//
// Inside is value > iso. The triangulation table is built here from a face-local rule: on a cube
// face whose two inside corners are diagonal (the ambiguous case) the inside corners are always
// separated. Both cubes sharing a face therefore cut it the same way, so the surface has no cracks:
// with close_boundary every mesh edge is shared by exactly two triangles, consistently oriented
// (counter-clockwise seen from the outside, the side of smaller values). Vertices on a grid edge
// are created once and shared by the four cubes around it (an indexed, welded mesh).
#include <cmath>
#include <cstdint>
#include <functional>

#include "core/mesh/mesh.h"

namespace pleno {

// Values at world points: pos [n, 3] -> value [n]. Called from the calling thread only (it may
// use ThreadPool::global() itself): one z-slice of grid samples per call, and with refine_steps
// one call per bisection step of a slice's vertices.
using ScalarFn = std::function<void(const float* pos, int64_t n, float* value)>;

// Samples at origin + (i, j, k) * spacing for i < nx, j < ny, k < nz (at least 2 per axis).
struct GridSpec {
  double origin[3] = {0, 0, 0};
  double spacing[3] = {1, 1, 1};
  int n[3] = {2, 2, 2};

  int64_t cells() const { return int64_t(n[0] - 1) * (n[1] - 1) * (n[2] - 1); }
};

// `resolution` samples along the box's longest side, the others in proportion (cubic cells),
// covering the box exactly.
GridSpec grid_for_box(const double min[3], const double max[3], int resolution);

struct MarchingCubesOptions {
  float iso = 0.0f;
  // Surround the grid by one layer of samples with value `outside_value` (< iso), so surfaces cut
  // by the grid boundary are capped just outside it and the mesh is closed.
  bool close_boundary = true;
  float outside_value = 0.0f;
  // Vertex normals from central differences of the samples (the negated gradient, pointing to
  // smaller values), interpolated along the cut edge; where the gradient vanishes, the area-weighted
  // triangle normal.
  bool normals = true;
  // Bisection steps on the field itself per vertex: the crossing is bracketed on the grid edge and
  // the bracket halved this many times (one field evaluation per vertex each) before the linear
  // interpolation inside it. 0: linear interpolation of the two grid samples, which for a sharply
  // varying field (an exponential density) can miss the iso-surface by most of a cell.
  int refine_steps = 0;
  // Optional: which samples of slice k need the field (mask [ny * nx], x fastest, 1 = evaluate).
  // Samples left out get outside_value: the caller promises they are not inside.
  std::function<void(int k, uint8_t* mask)> slice_mask;
};

struct MarchingCubesStats {
  int64_t cells = 0;              // cubes marched (including the boundary layer)
  int64_t samples_evaluated = 0;  // grid values the field computed (after the mask)
  int64_t samples_refined = 0;    // values the vertex bisection computed (refine_steps a vertex)
  float max_value = -INFINITY;    // largest of them (e.g. to suggest an iso-value when the mesh is empty)
  double seconds_field = 0;       // in the ScalarFn
  double seconds_total = 0;
};

Mesh marching_cubes(const ScalarFn& field, const GridSpec& grid, const MarchingCubesOptions& options = {},
                    MarchingCubesStats* stats = nullptr);

// The triangulation table (for tests): triangles of cube configuration `config` (bit c set: corner
// c inside; corner c = (c & 1, c >> 1 & 1, c >> 2 & 1)) as triples of edge ids. Edges 0-3 run along
// x from corners 0, 2, 4, 6; 4-7 along y from corners 0, 1, 4, 5; 8-11 along z from corners 0-3.
const std::vector<uint8_t>& marching_cubes_triangles(int config);

}  // namespace pleno
