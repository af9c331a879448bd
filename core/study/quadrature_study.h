#pragma once
// `pleno study quadrature`: how rendering error falls as cost rises. Renders analytic fields
// with closed-form ray integrals (core/study/analytic_fields.h) with each sampling strategy at
// increasing sample budgets and reports absolute error of colour and opacity against measured
// wall time per million rays.
//
// Methods (all composite with the production renderer, early termination at t_stop):
//   uniform       N stratified midpoint samples over the ray's box interval, N = 8 .. 4096
//   hierarchical  N coarse uniform + 2N importance samples from the coarse weights (NeRF); the
//                 cost includes the coarse pass
//   march_exact   the trainer's occupancy marcher (OccupancyGrid::march) with step = box
//                 diagonal / N through an exact_resolution^3 grid whose cells are marked from the
//                 field's EXACT analytic support (an oracle: the best a grid that fine can do)
//   march_grid    the same marcher through a grid_resolution^3 grid built by sampling the
//                 density (grid_samples_per_axis^3 points per cell, occupied when any exceeds
//                 grid_threshold, then dilated by grid_dilate cells); its build time is reported
//                 as setup, not per ray
// Timed per run: sampling, field evaluation at every sample, compositing. Errors are not timed.
#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/render/volume_renderer.h"

namespace pleno {

struct QuadratureStudyOptions {
  int64_t n_rays = 4096;
  uint64_t seed = 1;
  float t_stop = kDefaultTransmittanceStop;
  int grid_resolution = 64;
  int grid_samples_per_axis = 4;
  float grid_threshold = 0.01f;     // 1 / world unit
  int grid_dilate = 1;              // cells of dilation after sampling (conservative occupancy)
  int exact_resolution = 256;       // cells per axis of march_exact's grid
  double min_seconds = 0.05;        // repeat each configuration until its runs total this (>= 1 run)
  std::vector<std::string> fields;  // names to run (empty: all of quadrature_study_fields())
};

struct QuadratureRow {
  std::string field, method;
  int setting = 0;                          // N of the method (see the header comment)
  double samples_per_ray = 0;               // field evaluations per ray (all passes)
  double composited_per_ray = 0;            // samples composited before early termination (final pass)
  double colour_mae = 0, colour_max = 0;    // |C - C_exact| over rays and channels
  double opacity_mae = 0, opacity_max = 0;  // |O - O_exact| over rays
  double seconds_per_mray = 0;              // wall seconds per million rays
  double setup_seconds = 0;                 // one-off cost (occupancy grid build), not per ray
};

std::vector<QuadratureRow> run_quadrature_study(const QuadratureStudyOptions& options);

std::string quadrature_markdown(const std::vector<QuadratureRow>& rows);
std::string quadrature_csv(const std::vector<QuadratureRow>& rows);
nlohmann::json quadrature_json(const std::vector<QuadratureRow>& rows);
// Log-log plot (core/image/plot.h) of colour error against seconds per million rays, one panel per
// field, one line per method, as a PNG.
void write_quadrature_plot(const std::string& path, const std::vector<QuadratureRow>& rows);

}  // namespace pleno
