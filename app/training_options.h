#pragma once
// The trainer options `pleno train` and `pleno bench` start from, built in one place so the two
// commands train the same model the same way (tests/app/test_training_options.cpp).
#include <cstdint>
#include <string>

#include "core/nerf/trainer.h"

namespace pleno::app {

// Samples per step of the commands (instant-ngp's 2^18; the viewer keeps TrainerOptions' 2^16).
inline constexpr int64_t kCommandBatch = 1 << 18;

struct TrainingChoice {
  std::string model = "ngp";
  int64_t batch = kCommandBatch;  // target samples per step
  float lr = 0;                   // 0: the model's default (default_learning_rate)
  uint64_t seed = 0;
};

inline TrainerOptions trainer_options(const TrainingChoice& c) {
  TrainerOptions o;
  o.model = c.model;
  o.target_samples = c.batch;
  o.lr = c.lr;
  o.seed = c.seed;
  return o;
}

}  // namespace pleno::app
