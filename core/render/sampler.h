#pragma once
// Placing samples along rays: uniform stratified, hierarchical importance sampling from coarse
// weights (NeRF), and packing the occupancy grid's marches. Samplers never see the field.
//
// All produce packed segments (SampleBuffer, core/render/volume_renderer.h), front to back per ray,
// non-overlapping, inside each ray's [t_near, t_far]; `t` is where to evaluate the field.
// Randomness is counter-based (seed, ray index, sample index), so results are identical for
// any thread count.
#include <Eigen/Core>
#include <cstdint>
#include <functional>
#include <vector>

#include "core/camera/rays.h"
#include "core/render/volume_renderer.h"

namespace pleno {

// Uniform in [0, 1), a pure function of (seed, a, b).
float hash_uniform(uint64_t seed, uint64_t a, uint64_t b);

struct StratifiedOptions {
  int n_samples = 64;   // per non-empty ray
  bool jitter = false;  // false: evaluate at each stratum's midpoint; true: uniformly inside it
  uint64_t seed = 0;
};

// Splits each ray's interval into n_samples equal strata (the segments). Empty intervals and
// unbounded ones (t_far = inf) get no samples: bound the ray first (near/far or an AABB).
SampleBuffer sample_stratified(const std::vector<RayInterval>& intervals, const StratifiedOptions& options);

struct ImportanceOptions {
  int n_samples = 128;  // fine positions drawn per ray
  bool jitter = false;  // false: u_j = (j + 0.5) / n; true: (j + U) / n (stratified inverse CDF)
  uint64_t seed = 0;
  // pdf = (1 - uniform_mix) * w / sum(w) + uniform_mix * length / total length: keeps every
  // coarse segment reachable (NeRF pads weights by 1e-5 for the same reason). A ray whose
  // weights are all zero samples uniformly by length.
  float uniform_mix = 1e-2f;
};

// Hierarchical sampling: draws n_samples positions by inverse CDF from the piecewise-constant
// pdf of the coarse segments' weights [n_coarse_samples] (e.g. CompositeOutputs::weights) and
// splits each coarse segment at the positions falling inside it. The result keeps the coarse
// boundaries (as NeRF merges coarse and fine samples): at most n_coarse + n_samples segments per
// ray, evaluated at their midpoints; gaps between coarse segments stay gaps. Unbounded coarse
// segments are copied unchanged and never receive fine samples.
SampleBuffer sample_importance(const PackedSamples& coarse, const float* coarse_weights,
                               const ImportanceOptions& options);

// Marching through occupancy (OccupancyGrid::march, core/render/occupancy_grid.h, is the one
// marcher: the trainer, the renders and the quadrature study all step through it). march_one(ray,
// t_out) writes up to max_samples (t_begin, t_end) pairs of one ray into t_out [2 * max_samples]
// and returns their count; it is called concurrently from the pool's threads (thread-safe, must
// not use the pool). Packs every ray's segments, front to back, evaluated at their midpoints.
// Memory grows with the samples found, not n_rays * max_samples.
using MarchOneFn = std::function<int(int64_t ray, float* t_out)>;
SampleBuffer pack_marches(int64_t n_rays, int max_samples, const MarchOneFn& march_one);

}  // namespace pleno
