#pragma once
// A trained (or training) radiance field with everything needed to render it: the field
// network and its parameters, the occupancy grid that says where to sample, and the scene box
// that maps world space onto the field's [0, 1]^3.
//
// Two ways of placing samples, chosen by the field (Field::sampling()):
//  - occupancy marching (ngp): fixed steps through the occupied cells of the grid;
//  - hierarchical sampling (nerf): n_coarse stratified samples over the ray's interval in the
//    scene box, evaluated by a coarse copy of the network; n_fine samples drawn by inverse CDF
//    from the coarse weights (+ pdf_epsilon each) split the coarse segments, and the fine
//    network is evaluated at the midpoints of all of them (core/render/sampler.h). The grid is unused
//    (kept at one always-occupied cell) and never updated.
#include <Eigen/Geometry>
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <vector>

#include "core/camera/camera.h"
#include "core/nerf/field.h"
#include "core/image/image.h"
#include "core/render/occupancy_grid.h"
#include "core/render/scene_contraction.h"
#include "core/render/volume_renderer.h"
#include "core/util/uninit_vector.h"

namespace pleno {

struct RenderOptions {
  Eigen::Vector3f background{1.0f, 1.0f, 1.0f};
  float transmittance_stop = 1e-4f;  // early ray termination
  int max_samples_per_ray = 1024;
  int rays_per_batch = 1 << 14;      // rays marched and evaluated together
  // Marching steps along the inner cube's diagonal for this render; 0: the model's
  // render_march_steps() (grid models only; hierarchical ones sample as they trained).
  int march_steps = 0;
  // Rays a pixel is rendered with, on an s x s grid of its sub-pixel centres, averaged (1, 4, 9 or
  // 16); 0: the model's render_pixel_rays().
  int pixel_rays = 0;
};

// The side s of an s x s grid of rays a pixel (render and training pixel_rays): s for n = s * s
// with s in 1..4, else 0.
int pixel_rays_side(int n);

struct RenderedImage {
  ImageF rgb;                  // [h, w, 3], composited on the background
  std::vector<float> opacity;  // [h * w]
  std::vector<float> depth;    // [h * w], mean hit distance (composited depth / opacity); +inf where opacity is 0
  std::vector<float> samples;  // [h * w], field evaluations spent on each pixel
};

// The rule a training step's batch follows, shared by the trainer's truncation and the density
// pass's early stop so they cannot drift apart: the longest prefix of n rays whose samples
// (count(r) for ray r) add up to at most budget, and ray 0 in any case. Returns its length.
template <class Count>
int64_t rays_within_budget(int64_t n, int64_t budget, Count&& count) {
  int64_t total = 0;
  for (int64_t r = 0; r < n; ++r) {
    total += int64_t(count(r));
    if (r > 0 && total > budget) return r;
  }
  return n;
}

class NerfModel {
 public:
  // occupancy_cascades > 1 (scenes whose box is 2^(cascades-1) times their content, see
  // OccupancyGrid): the fine step covers the inner cube and rays cone-step outside it.
  // space (core/render/scene_contraction.h): the scene box mapped linearly onto the field's box
  // (object, the default) or contracted (unbounded scenes: one cascade, a grid model, the
  // resolution a multiple of 4; the box is then unused by marching).
  // march_steps: marching steps along the inner cube's diagonal (step_size()).
  NerfModel(const nlohmann::json& field_config, const Eigen::AlignedBox3d& aabb, int occupancy_resolution = 128,
            int occupancy_cascades = 1, const SceneSpace& space = {}, int march_steps = kDefaultMarchSteps);
  // instant-ngp's step: sqrt(3) / 1024 of the inner cube's side, below a pixel's footprint at
  // 800x800. Half as many steps trains better per step, and so per second, since a step's cost
  // follows its samples (lego_half, 2^17 samples a step: 25.68 against 25.30 dB after 400 steps,
  // 28.30 against 27.35 after 1,000, with 5.5 samples per trained ray instead of 9.8, so ~1.8x
  // the rays a step; bench/RESULTS.md): more rays teach more than finer quadrature of each.
  static constexpr int kInstantNgpMarchSteps = 1024;
  static constexpr int kDefaultMarchSteps = 512;
  NerfModel(const NerfModel& other);

  // The field (for hierarchical models the fine network; the coarse one is the same Field
  // evaluated with coarse_params()).
  const Field& field() const { return *m_field; }
  const FieldSampling& sampling() const { return m_sampling; }
  bool hierarchical() const { return m_sampling.hierarchical(); }
  // Parameters: the field's [field().n_params()], followed for hierarchical models by the
  // coarse copy's [field().n_params()]. params().data() is always the field's (fine) network.
  const Eigen::AlignedBox3d& aabb() const { return m_aabb; }
  std::vector<float>& params() { return m_params; }
  const std::vector<float>& params() const { return m_params; }
  const float* coarse_params() const { return hierarchical() ? m_params.data() + m_field->n_params() : nullptr; }
  // Groups of params() for the optimiser (the coarse copy's prefixed "coarse.").
  std::vector<ParamGroup> param_groups() const;
  // Deterministic initialisation of every network from seed (the coarse copy from seed + 1000).
  void init_params(uint64_t seed);
  OccupancyGrid& grid() { return m_grid; }
  const OccupancyGrid& grid() const { return m_grid; }

  const SceneSpace& space() const { return m_space; }
  // Marching step in world units: sqrt(3) / march_steps of the inner cube's side (with
  // contraction, of the inner region's cube: the step there).
  float step_size() const { return m_step; }
  int march_steps() const { return m_march_steps; }
  // instant-ngp's step for this box (sqrt(3) / 1024 of the inner cube's side, whatever
  // march_steps is): a fixed density scale for thresholds such as the mesh export's iso-level.
  float reference_step_size() const { return step_for(kInstantNgpMarchSteps); }
  // The step of `steps` (> 0) marching steps along the inner cube's diagonal.
  float step_for(int steps) const { return m_step * float(m_march_steps) / float(steps); }
  // Renders march at least at instant-ngp's step: training at a coarser step samples each ray
  // at a random offset (the jitter), so the field is fit to the mean over offsets, which one
  // fixed offset of the coarse lattice renders with the quadrature's error and a finer step
  // with less (lego_half, 1,000 steps trained at 512: 30.18 dB at 1,024 against 30.04;
  // bench/RESULTS.md). Models trained at a finer step render at their own.
  int render_march_steps() const { return std::max(m_march_steps, kInstantNgpMarchSteps); }
  // Rays a pixel renders with (RenderOptions::pixel_rays): a field trained on pixel means over
  // that many rays (TrainerOptions::pixel_rays) renders the same way. 1 by default.
  int render_pixel_rays() const { return m_pixel_rays; }
  void set_render_pixel_rays(int n);  // throws pleno::Error unless n is 1, 4, 9 or 16
  // Cone-stepping angle (step / distance) outside the inner cascade: 1/256 with cascades, else 0.
  float cone() const { return m_cone; }
  // World point -> field box [0, 1]^3 (through the contraction when space() has one).
  Eigen::Vector3f to_unit(const Eigen::Vector3f& p) const;

  // Marches one ray through the occupancy grid: writes (t0, t1) pairs and returns their count.
  int march(const Eigen::Vector3f& origin, const Eigen::Vector3f& dir, float near, float jitter, int max_samples,
            float* t_out) const;

  // Marches n rays (world origins, unit directions; jitter in [0, 1) per ray, or null for the
  // segment midpoints) in parallel (pack_marches): segments evaluated at their midpoints.
  SampleBuffer march_rays(const Eigen::Vector3f* origins, const Eigen::Vector3f* dirs, const float* jitter, int64_t n,
                         float near, int max_samples) const;
  // Marches n rays as march_rays does, but in rounds of a few samples per ray, evaluating the
  // density of each round (no colour) and stopping each ray where compositing would (its
  // transmittance falls below t_stop): returns only the samples before that point, which is
  // exactly what composite_forward composites of the whole march, without marching or
  // evaluating what lies behind surfaces. Writes their field inputs (pos, sample_dirs [ns, 3],
  // as sample_inputs) and, when `evaluated` is not null, adds how many samples the density
  // pass evaluated. With feed_grid every density evaluated is also accumulate()d into the
  // occupancy grid (hence not const). budget (0: none): the caller trains the longest prefix
  // of rays whose samples fit it (Trainer::step); those rays come out exact, and the rays from
  // the first that cannot fit stop as soon as that is known, with a part of their samples. The
  // rounds are sized from it (the samples it has left, spread over the live rays).
  // When `encoding` is not null it receives the field's encoding (Field::density_encoded) of
  // every sample the density pass evaluated [evaluated, field().encoding_width()], in evaluation
  // order, and `encoding_rows` (not null then) each returned sample's row in it, for
  // forward_encoded: the wide encodings are written once and never moved.
  SampleBuffer march_to_opacity(const Eigen::Vector3f* origins, const Eigen::Vector3f* dirs, const float* jitter,
                               int64_t n, float near, int max_samples, float t_stop, int64_t budget,
                               std::vector<float>* pos, std::vector<float>* sample_dirs, UninitVector<float>* encoding,
                               std::vector<int64_t>* encoding_rows, int64_t* evaluated, bool feed_grid = true);
  // Hierarchical sampling (hierarchical() only). Coarse: n_coarse stratified segments over each
  // ray's interval in the box (from `near`), evaluated at a uniform point of each stratum when
  // jitter (training), else at the midpoints; rays that miss the box get none. Fine: n_fine
  // inverse-CDF positions from the coarse weights [coarse.n_samples()] (plus pdf_epsilon each)
  // split the coarse segments (stratified when jitter, else at (j + 0.5) / n_fine), evaluated at
  // the midpoints; at most n_coarse + n_fine per ray. Pure functions of (seed, ray index).
  SampleBuffer coarse_samples(const Eigen::Vector3f* origins, const Eigen::Vector3f* dirs, int64_t n, float near,
                              bool jitter, uint64_t seed) const;
  SampleBuffer fine_samples(const SampleBuffer& coarse, const float* coarse_weights, bool jitter, uint64_t seed) const;
  // Field inputs of sampled or marched segments (evaluated at s.t): box positions [n_samples, 3]
  // and directions [n_samples, 3].
  void sample_inputs(const SampleBuffer& s, const Eigen::Vector3f* origins, const Eigen::Vector3f* dirs,
                     std::vector<float>* pos, std::vector<float>* sample_dirs) const;

  RenderedImage render(const Intrinsics& intr, const Pose& c2w, const RenderOptions& opts = {}) const;

  // Density at world points (for slices, meshing, the grid update).
  void density_world(const float* pos_world, int64_t n, float* sigma) const;
  // Refreshes the occupancy grid from the field (no-op for hierarchical models).
  void update_grid(uint64_t seed, float decay, float fraction);

 private:
  RenderedImage render_hierarchical(const Intrinsics& intr, const Pose& c2w, const RenderOptions& opts) const;
  // march() at a given step (world units) on the lattice from near + jitter * step.
  int march_at(const Eigen::Vector3f& origin, const Eigen::Vector3f& dir, float near, float jitter, float step,
               int max_samples, float* t_out) const;
  // The bounded box's march of a world ray from near, in the grid's box units (count unset);
  // false when the ray misses the box.
  bool box_ray(const Eigen::Vector3f& origin, const Eigen::Vector3f& dir, float near, float jitter, int max_samples,
               float* t_out, OccupancyGrid::MarchRay* ray) const;
  // One round of render's and march_to_opacity's marching: up to room_of(r) more samples of each
  // live ray r (alive: indices into origins/dirs), packed over the live rays into *m; a ray with
  // t_resume[r] < 0 starts from `near` with jitter[r] (0.5 when jitter is null), the others
  // resume at t_resume[r] on the same step lattice. ro, rd: the live rays' origins and
  // directions; seg: scratch of steps slots per ray.
  void march_round(const std::vector<int32_t>& alive, const Eigen::Vector3f* origins, const Eigen::Vector3f* dirs,
                   const float* jitter, float near, float step, const std::vector<float>& t_resume, int steps,
                   const std::function<int(int32_t)>& room_of, SampleBuffer* m, std::vector<Eigen::Vector3f>* ro,
                   std::vector<Eigen::Vector3f>* rd, std::vector<float>* seg) const;

  std::unique_ptr<Field> m_field;
  FieldSampling m_sampling;
  Eigen::AlignedBox3d m_aabb;
  Eigen::AlignedBox3f m_box;
  Eigen::Vector3f m_min, m_inv_size;
  float m_step;
  int m_march_steps;
  int m_pixel_rays = 1;
  float m_cone = 0.0f;
  SceneSpace m_space;
  std::vector<float> m_params;
  OccupancyGrid m_grid;
};

}  // namespace pleno
