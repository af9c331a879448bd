#pragma once
// The trainer options `pleno train` and `pleno bench` start from, built in one place so the two
// commands train the same model the same way (tests/app/test_training_options.cpp).
#include <cstdint>
#include <string>

#include "core/nerf/trainer.h"

namespace pleno::app {

// Trained samples per step of the commands (the viewer keeps TrainerOptions' 2^16). Half of
// instant-ngp's 2^18: on two cores more, smaller steps learn more per second (lego_half, 60 s:
// 371 steps and 25.23 dB at 2^17 against 248 and 25.15 at 2^18; bench/RESULTS.md).
inline constexpr int64_t kCommandBatch = 1 << 17;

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
