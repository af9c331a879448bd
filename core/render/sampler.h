#pragma once
// Placing samples along rays: uniform stratified, hierarchical importance sampling from coarse
// weights (NeRF), and occupancy-guided marching. Samplers never see the field: the marcher asks
// a caller-supplied occupancy callback (the trainer's grid, or an analytic bound in studies).
//
// All produce packed segments (SampleBuffer, core/render/volume_renderer.h), front to back per ray,
// non-overlapping, inside each ray's [t_near, t_far]; `t` is where to evaluate the field.
// Randomness is counter-based (seed, ray index, sample index), so results are identical for
// any thread count.
#include <Eigen/Core>
#include <cstdint>
#include <functional>
#include <limits>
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

struct MarchOptions {
  float step = 1.7320508f / 1024.0f;  // world units (instant-ngp: sqrt(3) / 1024 in the unit cube)
  // Exponential stepping: step_k = clamp(t_k * cone_angle, step, max_step); 0 = fixed steps.
  float cone_angle = 0.0f;
  float max_step = std::numeric_limits<float>::infinity();
  int max_samples = 1 << 16;  // cap of emitted samples per ray
  bool jitter = false;        // random offset of the step grid per ray (training)
  uint64_t seed = 0;
};

// occupied(p): is the world point p (a segment midpoint) possibly non-empty? Called concurrently
// from the pool's threads: must be thread-safe and must not use the pool.
using OccupancyFn = std::function<bool(const Eigen::Vector3f& p)>;
// Batch form: points [n, 3] world space -> occupied [n] (0 or 1). Same threading contract.
using OccupancyBatchFn = std::function<void(const float* points, int64_t n, uint8_t* occupied)>;

// Steps each ray through [t_near, t_far] and keeps the segments whose midpoint is occupied.
// Segments are clipped to the interval, so a ray's kept segments cover exactly its occupied steps.
SampleBuffer march_rays(const RayBatch& rays, const std::vector<RayInterval>& intervals, const MarchOptions& options,
                        const OccupancyFn& occupied);
SampleBuffer march_rays_batch(const RayBatch& rays, const std::vector<RayInterval>& intervals,
                              const MarchOptions& options, const OccupancyBatchFn& occupied);

}  // namespace pleno
