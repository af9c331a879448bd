#pragma once
// The trainer options `pleno train` and `pleno bench` start from, built in one place so the two
// commands train the same model the same way (tests/app/test_training_options.cpp).
#include <cstdint>
#include <string>

#include "core/nerf/trainer.h"

namespace pleno::app {

// Trained samples per step of the commands: TrainerOptions' 2^16, as the viewer's. A quarter of
// instant-ngp's 2^18: on two cores more, smaller steps learn more per second (lego_half, two
// alternated pairs at 60 s: 1,292 / 1,302 steps and 30.22 / 30.26 dB at 2^16 against 849 / 821
// and 29.77 / 29.78 at 2^17, the previous default, partly because 2^16 passes the decay's
// minimum step, 1,000, within 60 s; 300 s: 6,134 steps and 32.93 dB against 3,471 and 32.76;
// bench/RESULTS.md).
inline const int64_t kCommandBatch = TrainerOptions().target_samples;

struct TrainingChoice {
  std::string model = "ngp";
  int64_t batch = kCommandBatch;  // target samples per step
  float lr = 0;                   // 0: the model's default (default_learning_rate)
  uint64_t seed = 0;
  std::string scene = "auto";  // --scene (core/nerf/scene_choice.h)
  int appearance = -1;         // --appearance: -1 auto, 0 off, D per image (core/nerf/appearance_choice.h)
};

inline TrainerOptions trainer_options(const TrainingChoice& c) {
  TrainerOptions o;
  o.model = c.model;
  o.target_samples = c.batch;
  o.lr = c.lr;
  o.seed = c.seed;
  o.scene = c.scene;
  o.appearance_embedding = c.appearance;
  return o;
}

}  // namespace pleno::app
