#pragma once
// The NeRF training loop (instant-ngp style): each step samples random training pixels, marches
// their rays through the occupancy grid, finds with a cheap density-only pass where each ray
// becomes opaque, and trains on the samples before that point only (forward, composite, compare
// with the photo on a random background for RGBA data so the background is not baked into
// density, backward, one Adam step). The batch budget counts those trained samples, as
// instant-ngp counts its compacted samples. The density pass also feeds the occupancy grid,
// which is refreshed every few steps from those densities and a small random share of cells.
// The learning rate warms up and then decays over the run's budget (steps or seconds).
//
// Hierarchical models (nerf, FieldSampling::hierarchical()) instead sample each ray's interval
// in the scene box: the coarse network on stratified samples, the fine network on the coarse
// and inverse-CDF samples; the loss is the sum of both renders' losses, as the paper.
// No occupancy grid.
#include <chrono>
#include <cstdint>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "core/data/dataset.h"
#include "core/nerf/appearance_choice.h"
#include "core/nerf/error_map.h"
#include "core/nerf/nerf_model.h"
#include "core/nerf/scene_choice.h"
#include "core/nn/loss.h"
#include "core/nn/optimizer.h"
#include "core/nerf/snapshot.h"

namespace pleno {

struct TrainerOptions {
  std::string model = "ngp";
  // auto | object | unbounded | forward (core/nerf/scene_choice.h): how world space maps onto
  // the field. The library default keeps the scene box; the commands and the viewer pass auto.
  std::string scene = "object";
  nlohmann::json field_overrides = nlohmann::json::object();  // merged over the model's defaults
  // Per-image appearance embedding (core/nerf/appearance_choice.h): -1 = auto (off for now,
  // with the measured reason), 0 = off, D > 0 = D numbers per training image. Sets the
  // field's "appearance_embedding" (over field_overrides). The library default is off, as the
  // scene box; the commands and the viewer pass auto. The Trainer stores its decision here.
  int appearance_embedding = 0;
  // Trained samples per step (after compaction, as instant-ngp's 2^18 counts them); the
  // viewer and the train and bench commands all use this. On two cores more, smaller steps
  // learn more per second than instant-ngp's 2^18 or the earlier 2^17, though Adam's pass over
  // the tables is a fixed cost a step (lego_half: bench/RESULTS.md, app/training_options.h).
  // Hierarchical models: rays per step = target_samples / (n_coarse + n_fine) (the samples one
  // ray places), at most hierarchical_max_rays. A ray costs 2 n_coarse + n_fine = 256 evaluations
  // of an 8 x 256 MLP (~3.6 MFLOP each with the backward pass; measured ~20 k evaluations per
  // CPU-second): the train command's 2^18 would be 1365 rays, ~17 CPU-s per step; 256 rays take
  // ~3.3 CPU-s and learned faster per second than 128 or 512 (lego_half, equal compute).
  int64_t target_samples = 1 << 16;
  // A cap on a step's rays, not a target: with the coarser march a trained lego_half ray holds
  // ~4.4 samples after 2,000 steps (empty rays included), so 2^17 samples take ~30k rays.
  int max_rays = 1 << 16;
  int hierarchical_max_rays = 256;
  int max_samples_per_ray = 1024;
  // Marching steps along the diagonal of the box's inner cube (NerfModel's step size; instant-ngp
  // uses 1024). See NerfModel::kDefaultMarchSteps for the measurement behind the default.
  int march_steps = NerfModel::kDefaultMarchSteps;
  int occupancy_resolution = 128;
  int occupancy_every = 16;          // steps between grid updates (instant-ngp)
  // Steps between grid updates from step occupancy_early_steps on: the grown field's grid
  // changes slowly, and a refresh is ~45 ms of work. Measured (bench/RESULTS.md, seventeenth
  // session): 32 saves ~1.3 ms a step late on lego_half at the same PSNR. Snapshots from before
  // the option refresh every occupancy_every steps throughout (from_json).
  int occupancy_every_late = 32;
  int occupancy_warmup = 256;        // steps during which every update samples every cell (instant-ngp)
  float occupancy_fraction = 0.25f;  // share of the cells an update samples at random after the warm-up
  float occupancy_decay = 0.95f;
  // The grid's threshold cap (OccupancyGrid::set_threshold_cap): a cell is sampled when a step of
  // instant-ngp's length there is at least this opaque (or above the mean, if that is lower).
  float occupancy_threshold = OccupancyGrid::kMaxThreshold;
  // A higher cap for the first occupancy_early_steps steps (0: none). A young field's densities
  // are noise over much of the box; a higher cap early keeps fewer of those cells (the threshold
  // is then mostly the grid's mean), so more rays fit a step's sample budget while the field
  // forms; later the final cap keeps thin structures. Measured (bench/RESULTS.md): lego_half
  // +0.15 dB at 800 steps and +0.18 at 60 s, the same at 300 s; built-in +0.19 / +0.05 dB at
  // 400 / 800 steps; the fox within its run-to-run spread. Snapshots from before the options
  // trained without (from_json: 0 early steps).
  float occupancy_threshold_early = 0.03f;
  int64_t occupancy_early_steps = 1000;
  // The compaction pass's densities are update candidates too (each cell's maximum over the
  // samples in it). Off by default: measured, it keeps the grid fuller early in training
  // (a maximum over many samples of a noisy young field), so fewer rays fit a step.
  bool occupancy_from_samples = false;
  // Train only on the samples before each ray's early termination, found by a density-only pass
  // over the marched samples (false: train on every marched sample; same gradient, more work).
  bool compact = true;
  float lr = 0;  // Adam learning rate; 0 = the model's (default_learning_rate), resolved by the Trainer
  float beta1 = 0.9f, beta2 = 0.99f, eps = 1e-15f;
  float weight_decay = 1e-6f;
  LossConfig loss;  // of the rendered colour against the photo (the reported PSNR is always from the MSE)
  // The learning-rate schedule over the run's budget: the budget is budget_steps or
  // budget_seconds of training (whichever is reached first; 0 = not set). Without a budget the
  // rate warms up and then stays constant.
  int64_t budget_steps = 0;
  double budget_seconds = 0;
  // The decay pays only once the field is near what the constant rate can reach: on lego_half
  // (bench/RESULTS.md) x0.1 over the second half of a 2,000-step budget gains +0.54 and +0.70 dB
  // (two seeds), over the second half of 1,000 steps it loses 0.47 dB and of 500 steps 0.06. So
  // the rate decays over the second half of the budget, but never before step
  // lr_decay_min_step: short runs (a 60-s budget is ~500 steps) keep the constant rate.
  int lr_warmup_steps = 0;         // linear from 1% of lr over these steps
  float lr_decay_start = 0.5f;     // fraction of the budget where the decay starts
  float lr_final_factor = 0.1f;    // lr multiplier at the end of the budget (exponential from lr_decay_start)
  int64_t lr_decay_min_step = 1000;  // no decay before this step (the rate then joins the curve)
  bool random_background = true;
  // Where inside its pixel a training ray passes: uniformly within this fraction of the pixel's
  // width and height around its centre (1: anywhere in the pixel, 0: through the centre).
  // A ray's target is its pixel's value, the mean over the pixel's whole footprint; a field fit
  // to rays spread over the footprint learns that mean blurred once more by the spread, and
  // renders (at pixel centres) a blurrier image than the photos. Measured (bench/RESULTS.md,
  // 1,500 steps): lego_half 30.37-30.54 dB over three seeds at 1, 31.61 at 0.25, 31.29-31.64
  // at 0; built-in 32.89 at 1, 34.00 at 0.25, 33.74 at 0. A bilinear target at the ray's
  // position instead of the pixel's value scored lower on both (30.86 / 31.92 at 1).
  // Snapshots from before the option trained at 1.
  float pixel_jitter = 0.25f;
  // Rays a training pixel is rendered with once the run has trained pixel_rays_epochs pixels per
  // training pixel (one ray a pixel before), averaged before the loss compares the mean with the
  // photo's value: 1, 4, 9 or 16, one uniformly inside each cell of an s x s grid over the pixel
  // (pixel_jitter is for single rays). A pixel's value is the mean over its footprint, so the
  // field learns the scene unfiltered, and renders the same rays a pixel
  // (NerfModel::render_pixel_rays) whatever a new view's footprint is. A single ray learns the
  // photos filtered at the training views' footprints. Grid models (ngp) only.
  // 0 (the default): 4 for grid models, 1 for nerf; the Trainer stores its decision here.
  // Measured (bench/RESULTS.md, eighteenth session): the built-in scene 36.73 dB at 300 s against
  // 34.07 with one ray throughout, lego_half 35.53 at 1,800 s against 34.73; 9 rays learn less per
  // step than 4.
  int pixel_rays = 0;
  // From the start, 4 rays a pixel draw a quarter of the pixels a step: a young field learns less
  // from them than from all of its photos' pixels (lego_half, 1,500 steps: 28.71 dB against 31.60;
  // the built-in scene's 100 small views, each seen many times, gain 1.25 dB even so). 8 epochs
  // are ~5,600 steps on lego_half and ~1,000 on the built-in scene.
  double pixel_rays_epochs = 8;
  // Pixel selection by error (torch-ngp's error map; grid models): each training image is cut
  // into error_map_resolution^2 cells holding a running mean of the squared error of the rays
  // trained in them; a ray picks a cell with probability proportional to its error (with a
  // share error_map_uniform of the rays picked uniformly, so no cell starves) and a pixel
  // uniformly inside the cell. 0 = off (every pixel equally likely). The map is not saved in
  // snapshots: a resumed run starts it afresh.
  int error_map_resolution = 0;
  float error_map_uniform = 0.25f;
  float transmittance_stop = 1e-4f;  // early ray termination
  // Evaluation with an exponential moving average of the parameters (instant-ngp's Ema optimiser
  // wrapper, decay 0.95): ema = d ema + (1 - d) params after every applied step, debiased by
  // 1 - d^t; eval_model() renders with it. 0 = off (renders use the trained parameters).
  float ema_decay = 0.0f;
  uint64_t seed = 0;

  // The occupancy grid's threshold cap for a grid refreshed after `steps` steps.
  float occupancy_threshold_at(int64_t steps) const {
    return steps < occupancy_early_steps ? occupancy_threshold_early : occupancy_threshold;
  }
  // Whether the grid is refreshed after `steps` steps.
  bool occupancy_refresh_at(int64_t steps) const {
    return steps % (steps < occupancy_early_steps ? occupancy_every : occupancy_every_late) == 0;
  }
  // Multiplier of lr for the step with 0-based index `step`, `progress` (0..1) of the budget done.
  double lr_factor(int64_t step, double progress) const;

  nlohmann::json to_json() const;
  static TrainerOptions from_json(const nlohmann::json& j);
};

struct StepStats {
  int64_t step = 0;          // steps taken so far (after this one)
  double loss = 0;           // mean squared error of this batch
  double psnr = 0;           // of this batch
  int64_t rays = 0;
  int64_t samples = 0;       // samples trained (forward + backward)
  int64_t marched = 0;       // samples marched (the density pass saw them; = samples without compaction)
  double lr = 0;             // learning rate of this step
  double seconds = 0;        // wall time of this step
  // Where the step's wall time went (grid models; the hierarchical step fills only optimizer):
  // ray sampling and marching with its density pass, forward + backward, the optimiser step
  // (including the gradient check), the occupancy refresh.
  double seconds_march = 0, seconds_train = 0, seconds_optimizer = 0, seconds_grid = 0;
  bool skipped = false;      // non-finite loss or gradient: no update applied
};

// One step's training rays: random pixels of random training views, jittered around the pixel's
// centre (TrainerOptions::pixel_jitter), with their targets composited on the background (random
// per ray for RGBA data when asked); `jitter` is each ray's offset along its march.
struct TrainingRays {
  std::vector<Eigen::Vector3f> origins, dirs, target, background;  // [n], world space
  std::vector<float> jitter;                                       // [n], in [0, 1)
  std::vector<int32_t> cell;                                       // [n], error-map cell, or empty
  std::vector<int32_t> image;  // [n], the training view each ray is from: its conditioning (appearance)
};

// n training rays drawn with step_seed (Trainer::step passes its step's). With an error map (not
// empty), a share 1 - uniform of the rays picks its cell by error and a pixel uniformly inside it.
// rays_per_pixel (1, 4, 9, 16; dividing n): consecutive rays of one pixel, one inside each cell of
// the pixel's grid (a single ray: within pixel_jitter of the centre).
TrainingRays sample_training_rays(const Dataset& data, const TrainerOptions& options, int n, uint64_t step_seed,
                                  const ErrorMap& error_map, int rays_per_pixel = 1);

// The loss of pixels rendered with k rays each (TrainerOptions::pixel_rays; rays [p k, (p+1) k)
// are pixel p's, ray_target [n_rays, 3] repeats each pixel's target): pixel_rgb [n_rays / k, 3]
// receives the rays' means, the loss (compute_loss) compares those with the targets, and
// d_ray_rgb [n_rays, 3] receives dloss/d(ray colour) (overwritten). k = 1 is compute_loss itself.
struct PixelLoss {
  double loss = 0;    // compute_loss over the pixels
  double sq_err = 0;  // sum of the pixels' squared errors over the channels
};
PixelLoss pixel_mean_loss(const LossConfig& cfg, const float* ray_rgb, const float* ray_target, int64_t n_rays, int k,
                          float* pixel_rgb, float* d_ray_rgb);

// The learning rate a model trains with unless told otherwise: ngp 1e-2 (instant-ngp), nerf 2e-3
// (measured for short budgets; the paper's 5e-4 is for 300k steps).
float default_learning_rate(const std::string& model);

class Trainer {
 public:
  // options.lr <= 0 takes default_learning_rate(options.model); options() reports the value used.
  Trainer(std::shared_ptr<const Dataset> dataset, const TrainerOptions& options);
  // Resumes from a snapshot (config, parameters, optimiser and grid state).
  Trainer(std::shared_ptr<const Dataset> dataset, const Snapshot& snapshot);

  StepStats step();

  int64_t steps() const { return m_step; }
  int64_t skipped_steps() const { return m_skipped; }
  double train_seconds() const { return m_seconds; }  // wall time of all steps so far
  // Share of the budget done (0 without a budget), and the learning rate of the next step.
  double progress() const;
  double learning_rate() const;
  double mean_samples_per_ray() const { return m_samples_per_ray; }
  // Pixels trained so far (a pixel of several rays counts once), and the rays a pixel the next
  // step trains with (TrainerOptions::pixel_rays once pixel_rays_epochs is reached, else 1).
  int64_t pixels_trained() const { return m_pixels_trained; }
  int pixel_rays_now() const;
  const NerfModel& model() const { return *m_model; }
  // The model evaluations and renders should use: model() with the parameters' moving average
  // when TrainerOptions::ema_decay > 0 (refreshed on each call), else model() itself.
  const NerfModel& eval_model() const;
  const TrainerOptions& options() const { return m_options; }
  const Dataset& dataset() const { return *m_dataset; }
  // The scene kind decided for options().scene (a resumed run: the snapshot's).
  const SceneChoice& scene_choice() const { return m_scene; }
  // The appearance embedding decided for options().appearance_embedding (a resumed run: the
  // snapshot field's).
  const AppearanceChoice& appearance_choice() const { return m_appearance; }

  Snapshot snapshot() const;

 private:
  void init();
  StepStats step_hierarchical();
  // Forward, composite, loss and backward of one chunk of rays [r0, r0 + s.n_rays) of a batch of
  // n_batch rays: adds the loss (as its share of the batch mean) to *loss and the squared error to
  // *sq_err, and the gradient into d_params. weights_out [s.n_samples()] when not null; encoding:
  // the field's encoding of the samples, sample i's in row encoding_rows[i] (Field::forward_encoded),
  // or null. ray_cond: the chunk's rays' conditioning (ray k's image at ray_cond.image[k]),
  // repeated over their samples for the field.
  void train_chunk(const PackedSamples& s, const float* pos, const float* dir, const SampleConditioning& ray_cond,
                   const float* encoding,
                   const int64_t* encoding_rows, const float* params, float* d_params, const float* target, const float* background,
                   int64_t n_batch, double* loss, double* sq_err, float* weights_out);
  // Clears m_grads unless the last optimiser update did, and marks it in use.
  void clear_stale_gradient();
  // Adam step (skipped for a non-finite loss or gradient, or an empty batch) and the counters.
  void finish_step(StepStats* stats, bool has_samples, double loss, double sq_err, int64_t n_rays,
                   std::chrono::steady_clock::time_point t_start);

  std::shared_ptr<const Dataset> m_dataset;
  TrainerOptions m_options;
  SceneChoice m_scene;
  AppearanceChoice m_appearance;
  std::unique_ptr<NerfModel> m_model;
  std::unique_ptr<Adam> m_adam;
  std::vector<float> m_grads;  // zero between steps: the optimiser's update clears it
  bool m_grads_dirty = false;  // a step accumulated into m_grads and no optimiser update cleared it
  int64_t m_step = 0, m_skipped = 0;
  int64_t m_pixels_trained = 0;
  int64_t m_train_pixels = 0;  // pixels of the training views
  int m_step_pixel_rays = 1;   // of the step in progress
  double m_seconds = 0;
  double m_samples_per_ray = 256.0;  // running estimate of trained samples per ray, sizing the next batch
  // The compaction pass's encoding of the samples it evaluated, and each trained sample's row in
  // it (reused by their forward).
  UninitVector<float> m_encoding;
  std::vector<int64_t> m_encoding_rows;
  ErrorMap m_error_map;  // TrainerOptions::error_map_resolution > 0 (made at the first step)
  std::vector<float> m_ema;                      // ema_decay > 0: the moving average (not debiased)
  int64_t m_ema_steps = 0;
  mutable std::unique_ptr<NerfModel> m_ema_model;  // eval_model()'s copy
  // Scratch of train_chunk, reused between chunks and steps.
  std::vector<float> m_sigma, m_rgb, m_d_sigma, m_d_rgb, m_pred, m_d_pred, m_pixel_pred;
  CompositeTape m_tape;  // the chunk's forward composite, for its backward
  ConditioningBuffer m_conditioning;
};

// A model restored from a snapshot, for rendering and evaluation without training.
std::unique_ptr<NerfModel> model_from_snapshot(const Snapshot& snapshot);

}  // namespace pleno
