#pragma once
// Emission-absorption compositing of packed ray samples, forward and backward.
//
// Samples are packed per ray (CSR): ray r owns samples [offsets[r], offsets[r + 1]), ordered
// front to back. Sample i is the segment [t0_i, t1_i] of its ray (t along the unit direction,
// world units; t1_i = +inf is an unbounded last segment) with density sigma_i (1 / world unit)
// and colour c_i, constant over the segment. Segments may leave gaps (skipped empty space).
//
// Numerics (docs/ARCHITECTURE.md section 4):
//   sigma_i   <- sigma_i clamped to [0, FLT_MAX]; NaN and negative read as 0
//   tau_i      = sigma_i * delta_i, delta_i = t1_i - t0_i, defined as 0 whenever sigma_i = 0 or
//                delta_i <= 0 (so inf * 0 never forms: sigma = inf with delta = 0 gives 0, sigma = 0
//                on an infinite segment gives 0); sigma_i > 0 on an infinite segment gives +inf
//   alpha_i    = -expm1(-tau_i)      (exact for tiny tau; exactly 1 for tau = inf)
//   T_i        = exp(-S_i), S_i = sum_{j<i} tau_j accumulated in double (never a product of
//                (1 - alpha), never a division by (1 - alpha))
//   w_i        = T_i alpha_i
//   opacity    = -expm1(-S_end) = 1 - T_end, in [0, 1] by construction
//   colour     = sum_i w_i c_i + max(0, 1 - opacity) * background
//   depth      = sum_i w_i m_i, m_i = (t0_i + t1_i) / 2 (m_i = t0_i on an unbounded segment);
//                unnormalised (divide by opacity for the mean hit distance). When the output
//                opacity is exactly 0 the depth is kNoDepth (+inf, as View::depth marks "hits
//                nothing") and its gradient is zero.
//
// Early termination: a ray stops before sample i when T_i < t_stop (default 1e-4) or T_i = 0;
// samples from there on get weight 0 and zero gradients, and the rest of the ray is replaced by
// the background with weight T_i. Error bound: with colours and background in [0, 1] the
// colour differs from the full march by at most T_i < t_stop per channel, the opacity by
// T_i - T_end < t_stop, and the depth by at most t_stop * t_max. The backward pass
// differentiates exactly the terminated forward function.
//
// Threads: parallel over rays on ThreadPool::global(); each ray is computed by one thread with
// a fixed operation order, so results are bit-identical for any thread count. Do not call from
// inside a parallel_for body.
#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

namespace pleno {

inline constexpr float kDefaultTransmittanceStop = 1e-4f;
inline constexpr float kNoDepth = std::numeric_limits<float>::infinity();

// Density activation of the field's first output (instant-ngp's trunc_exp): forward exp(x),
// clamped to FLT_MAX so a huge pre-activation gives a finite (and, in the renderer, fully
// opaque) density; backward factor d sigma / d x = exp(clamp(x, -15, 15)), so one pre-activation
// of 1e4 cannot produce an inf gradient (the factor is at most exp(15) ~ 3.3e6).
inline float density_activation(float x) {
  return std::min(std::exp(x), std::numeric_limits<float>::max());
}
inline float density_activation_grad(float x) {
  return std::exp(std::clamp(x, -15.0f, 15.0f));
}

// Non-owning view of packed samples.
struct PackedSamples {
  int64_t n_rays = 0;
  const int64_t* offsets = nullptr;  // [n_rays + 1], non-decreasing, offsets[0] = 0
  const float* t0 = nullptr;         // [n_samples], segment start, world units along the unit direction
  const float* t1 = nullptr;         // [n_samples], segment end (>= t0; may be +inf)

  int64_t n_samples() const { return n_rays > 0 ? offsets[n_rays] : 0; }
};

// Owning packed samples, as the samplers produce them. `t` is where the field is evaluated for
// each segment (the midpoint, or a jittered point inside the segment).
struct SampleBuffer {
  std::vector<int64_t> offsets{0};  // [n_rays + 1]
  std::vector<float> t0, t1, t;     // [n_samples], world units along the ray

  int64_t n_rays() const { return int64_t(offsets.size()) - 1; }
  int64_t n_samples() const { return offsets.back(); }
  int64_t count(int64_t ray) const { return offsets[size_t(ray) + 1] - offsets[size_t(ray)]; }
  PackedSamples view() const { return PackedSamples{n_rays(), offsets.data(), t0.data(), t1.data()}; }
  // Keeps the first n rays (and their samples).
  void truncate(int64_t n);
  // Sizes t0, t1 and t for offsets.back() samples.
  void resize_samples() {
    t0.resize(size_t(n_samples()));
    t1.resize(size_t(n_samples()));
    t.resize(size_t(n_samples()));
  }
  // Positions origin + t * direction of every sample: [n_samples, 3], world space. `origins` and
  // `directions` are [n_rays, 3].
  std::vector<float> positions(const float* origins, const float* directions) const;
};

// Builds CSR offsets [n_rays + 1] from each sample's ray index (non-decreasing) [n_samples].
std::vector<int64_t> offsets_from_ray_indices(const int32_t* ray_index, int64_t n_samples, int64_t n_rays);

struct CompositeOptions {
  float t_stop = kDefaultTransmittanceStop;   // early termination threshold; 0 disables (T = 0 still stops)
  Eigen::Vector3f background{0, 0, 0};        // linear RGB, used when background_per_ray is null
  const float* background_per_ray = nullptr;  // [n_rays, 3] or null
};

// Compositing a ray in pieces, for rendering with early termination (a few samples of each ray
// are marched and evaluated at a time, and rays stop being marched once they are opaque). A ray's
// pieces continued in order on one state give exactly composite_forward's result over all of them.
struct RayCompositeState {
  double rgb[3] = {0, 0, 0};
  double depth = 0;      // sum w_i m_i
  double S = 0;          // optical depth composited
  bool stopped = false;  // transmittance fell below t_stop (or to 0): later samples would not count
};

// What a forward composite computed that its backward would compute again: each ray's totals
// and termination, each composited sample's transmittance T_i and weight w_i (in double, the
// values the backward's sweeps reproduce exactly). Filled by composite_forward when asked for.
struct CompositeTape {
  std::vector<RayCompositeState> totals;  // [n_rays]
  std::vector<int64_t> stop;              // [n_rays]: first sample not composited
  std::vector<double> T, w;               // [n_samples]; set for composited samples only
};

// Caller-owned outputs; any pointer but rgb may be null.
struct CompositeOutputs {
  float* rgb = nullptr;             // [n_rays, 3]
  float* opacity = nullptr;         // [n_rays], in [0, 1]
  float* depth = nullptr;           // [n_rays], sum w_i m_i, or kNoDepth when opacity == 0
  float* weights = nullptr;         // [n_samples], w_i (0 after termination)
  int32_t* n_composited = nullptr;  // [n_rays], samples before termination (statistics)
  CompositeTape* tape = nullptr;    // for composite_backward (sized here)
};

// Forward compositing. sigma: [n_samples]; rgb: [n_samples, 3].
void composite_forward(const PackedSamples& samples, const float* sigma, const float* rgb,
                       const CompositeOptions& options, const CompositeOutputs& out);

// How many samples of a ray composite_forward would composite before early termination
// (CompositeOutputs::n_composited), from the densities alone, for a ray marched in pieces: the
// trainer's density pass trains only on the samples that count. Continues the ray's optical
// depth *S (0 at its start) over samples [b, e), returns how many of them composite, and sets
// *stopped once later samples would not (the transmittance fell below t_stop).
int64_t composite_count_continue(double* S, bool* stopped, int64_t b, int64_t e, const float* t0, const float* t1,
                                 const float* sigma, float t_stop);

// Continues s over samples [b, e) (t0, t1, sigma [n], rgb [n, 3]); returns how many it composited.
int64_t composite_continue(RayCompositeState& s, int64_t b, int64_t e, const float* t0, const float* t1,
                           const float* sigma, const float* rgb, float t_stop);
// The ray's outputs from its state (as composite_forward writes them): rgb [3] over the
// background [3], opacity and depth (any may be null but rgb).
void composite_finish(const RayCompositeState& s, const float* background, float* rgb, float* opacity, float* depth);

// Backward compositing. Given dL/d(ray colour) [n_rays, 3] and optionally dL/d(opacity) [n_rays]
// and dL/d(depth) [n_rays] (null = 0), WRITES dL/dsigma [n_samples] and dL/dc [n_samples, 3] for
// every sample (0 after termination). Without a tape it recomputes T from the inputs (two forward
// sweeps per ray: totals, then suffix sums as total - prefix in double), so nothing per sample
// need be stored between forward and backward; pass the same inputs and options as the forward.
//   dL/dtau_i = sum_ch g_ch (T_{i+1} c_i - sum_{k>i} w_k c_k - T_end bg) + g_O T_end
//             + g_D (T_{i+1} m_i - sum_{k>i} w_k m_k)
//   dL/dsigma_i = dL/dtau_i * delta_i; 0 where sigma was clamped (NaN, negative, or above
//   FLT_MAX: the clamp's derivative) and on an unbounded segment (alpha is a step function of
//   sigma there, 0 at sigma = 0 and 1 above, so no finite derivative exists).
// With the forward's tape (same inputs and options) it reads T_i and w_i instead of recomputing
// them (no exponentials per sample): the same floats.
void composite_backward(const PackedSamples& samples, const float* sigma, const float* rgb,
                        const CompositeOptions& options, const float* d_ray_rgb, const float* d_ray_opacity,
                        const float* d_ray_depth, float* d_sigma, float* d_rgb, const CompositeTape* tape = nullptr);

// Convenience owning form of composite_forward.
struct CompositeResult {
  std::vector<float> rgb;             // [n_rays, 3]
  std::vector<float> opacity;         // [n_rays]
  std::vector<float> depth;           // [n_rays]
  std::vector<float> weights;         // [n_samples] when requested, else empty
  std::vector<int32_t> n_composited;  // [n_rays]
};
CompositeResult composite(const PackedSamples& samples, const float* sigma, const float* rgb,
                          const CompositeOptions& options, bool want_weights = false);

// An optimiser step is meaningful only when some sample can receive a gradient: a batch where
// every ray missed the scene has a finite loss (rays are pure background) but no step.
inline bool batch_has_samples(const PackedSamples& samples) {
  return samples.n_samples() > 0;
}

}  // namespace pleno
