#pragma once
// The NeRF training loop (instant-ngp style): each step samples random training pixels, marches
// their rays through the occupancy grid, evaluates the field at every sample, composites,
// compares with the photo (on a random background for RGBA data, so the background is not
// baked into density), backpropagates and takes one Adam step. The occupancy grid is refreshed
// from the field every few steps.
//
// Hierarchical models (nerf, FieldSampling::hierarchical()) instead sample each ray's interval
// in the scene box: the coarse network on stratified samples, the fine network on the coarse
// and inverse-CDF samples; the loss is the sum of both renders' squared errors, as the paper.
// No occupancy grid.
#include <cstdint>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "core/data/dataset.h"
#include "core/nerf/nerf_model.h"
#include "core/nn/optimizer.h"
#include "core/nerf/snapshot.h"

namespace pleno {

struct TrainerOptions {
  std::string model = "ngp";
  nlohmann::json field_overrides = nlohmann::json::object();  // merged over the model's defaults
  // Field evaluations per step. 2^16 keeps interactive sessions (the viewer) responsive; the
  // train and bench commands ask for 2^18 (instant-ngp's value), where the fixed per-step costs
  // (Adam over every hash entry, the gradient reset) are amortised: measured under equal load,
  // 0.60 M samples/s at 2^18 against 0.32 M at 2^16.
  // Hierarchical models: rays per step = target_samples / (n_coarse + n_fine) (the samples one
  // ray places), at most hierarchical_max_rays. A ray costs 2 n_coarse + n_fine = 256 evaluations
  // of an 8 x 256 MLP (~3.6 MFLOP each with the backward pass; measured ~20 k evaluations per
  // CPU-second): the train command's 2^18 would be 1365 rays, ~17 CPU-s per step; 256 rays take
  // ~3.3 CPU-s and learned faster per second than 128 or 512 (lego_half, equal compute).
  int64_t target_samples = 1 << 16;
  int max_rays = 1 << 15;
  int hierarchical_max_rays = 256;
  int max_samples_per_ray = 1024;
  int occupancy_resolution = 128;
  int occupancy_every = 16;     // steps between grid updates
  int occupancy_warmup = 256;   // steps during which every cell is refreshed
  float occupancy_decay = 0.95f;
  float lr = 0;  // Adam learning rate; 0 = the model's (default_learning_rate), resolved by the Trainer
  float beta1 = 0.9f, beta2 = 0.99f, eps = 1e-15f;
  float weight_decay = 1e-6f;
  bool random_background = true;
  float transmittance_stop = 1e-4f;  // early ray termination
  uint64_t seed = 0;

  nlohmann::json to_json() const;
  static TrainerOptions from_json(const nlohmann::json& j);
};

struct StepStats {
  int64_t step = 0;          // steps taken so far (after this one)
  double loss = 0;           // mean squared error of this batch
  double psnr = 0;           // of this batch
  int64_t rays = 0, samples = 0;
  double seconds = 0;        // wall time of this step
  bool skipped = false;      // non-finite loss or gradient: no update applied
};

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
  double mean_samples_per_ray() const { return m_samples_per_ray; }
  const NerfModel& model() const { return *m_model; }
  const TrainerOptions& options() const { return m_options; }
  const Dataset& dataset() const { return *m_dataset; }

  Snapshot snapshot() const;

 private:
  void init();
  StepStats step_hierarchical();

  std::shared_ptr<const Dataset> m_dataset;
  TrainerOptions m_options;
  std::unique_ptr<NerfModel> m_model;
  std::unique_ptr<Adam> m_adam;
  std::vector<float> m_grads;
  int64_t m_step = 0, m_skipped = 0;
  double m_samples_per_ray = 256.0;  // running estimate of marched samples per ray, sizing the next batch
};

// A model restored from a snapshot, for rendering and evaluation without training.
std::unique_ptr<NerfModel> model_from_snapshot(const Snapshot& snapshot);

}  // namespace pleno
