#pragma once
// The headless training job shared by `pleno train` and the default job without a display.
#include <cstdint>
#include <string>

#include "app/training_options.h"

namespace pleno::app {

// model, batch, lr (0 = the model's default) and seed: TrainingChoice, shared with `pleno bench`.
struct TrainArgs : TrainingChoice {
  std::string data = "builtin:default";
  double seconds = 0;      // training wall-clock budget (0 = use steps)
  int64_t steps = 0;       // step budget (0 = use seconds)
  std::string out = "runs/train";
  double eval_every = 0;   // seconds of training between test evaluations (0 = only at the end)
  int eval_views = 8;      // views per intermediate evaluation
  int final_views = 0;     // views of the final evaluation and renders (0 = all)
  int threads = 0;
  int downscale = 1;
  bool json = false;
  std::string resume;      // snapshot to resume from
  bool skip_missing = false;  // skip frames whose image file is missing (DatasetOptions::skip_missing_images)
  double save_every = 0;   // wall-clock seconds between snapshot saves while training (0 = only at the end)
};

int run_training(const TrainArgs& args);

}  // namespace pleno::app
