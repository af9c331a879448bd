#pragma once
// Evaluation of a model on a dataset split: renders every view, composites the ground truth on
// the dataset background and reports PSNR and SSIM per view and their means.
#include <functional>
#include <string>
#include <vector>

#include "core/data/dataset.h"
#include "core/nerf/nerf_model.h"

namespace pleno {

struct ViewScore {
  std::string name;
  double psnr = 0, ssim = 0;
  double render_seconds = 0;
};

struct EvalResult {
  std::vector<ViewScore> views;
  double mean_psnr = 0, mean_ssim = 0;   // PSNR averaged per view, as the NeRF papers (capped at 100 dB)
  double mean_render_seconds = 0;
  double mean_samples_per_ray = 0;
};

// The view's pixels as float RGB composited on `background`.
ImageF ground_truth_rgb(const View& view, const Eigen::Vector3f& background);

// Indices of n of `count` items spread evenly over them (i * count / n for i < n; all when n is 0
// or at least count). The test views of a NeRF-synthetic scene follow one path around the object,
// so its first views are one arc of it: on lego_half the first 20 of 200 score 30.66 dB where all
// 200 score 32.05 (a 3,000-step field), and every tenth view is the fair sample.
std::vector<size_t> spread_selection(size_t count, size_t n);

struct EvalOptions {
  int max_views = 0;                 // at most this many views, spread evenly (spread_selection); 0 = all
  std::string image_dir;             // when set, writes <name>.png renders and <name>_error.png here
  // Called after each view with (views done, views in all, seconds so far), for progress lines.
  std::function<void(size_t, size_t, double)> progress;
};

EvalResult evaluate(const NerfModel& model, const Dataset& data, const std::vector<View>& views,
                    const EvalOptions& opts = {});

// What a renderer gives evaluate_views for one view: the image on the dataset's background and,
// when it knows them, the field evaluations it spent and the rays they were spent on.
struct EvalRender {
  ImageF rgb;
  double samples = 0, rays = 0;
};
// evaluate()'s loop over any renderer (the field's, or the baked scene's GL path in ui/): times
// each render, scores it against the ground truth, writes the images and reports progress as
// EvalOptions says, and averages. render(view) may throw pleno::Error.
EvalResult evaluate_views(const Dataset& data, const std::vector<View>& views, const EvalOptions& opts,
                          const std::function<EvalRender(const View&)>& render);

}  // namespace pleno
