// `pleno train` and `pleno bench` build their trainer options through app/training_options.h;
// for the same model they must resolve the same configuration (learning rate included).
#include <gtest/gtest.h>

#include <memory>

#include "app/train_run.h"
#include "core/data/dataset_io.h"
#include "core/nerf/resolved_config.h"
#include "core/nerf/trainer.h"

namespace pleno::app {
namespace {

TEST(TrainingOptions, TrainAndBenchResolveTheSameConfigurationPerModel) {
  const auto data =
      std::make_shared<const Dataset>(load_dataset("builtin:default?size=16&views=4&test_views=1&supersample=1"));
  for (const char* model : {"ngp", "nerf"}) {
    SCOPED_TRACE(model);
    TrainArgs train;  // what `pleno train DATA --model M` starts from
    train.model = model;
    const TrainingChoice bench{model, kCommandBatch, 0.0f, 0};  // what `pleno bench DATA --model M` passes
    const Trainer t(data, trainer_options(train)), b(data, trainer_options(bench));
    // The model's own default, not a command-line default that overrides it (train used 1e-2
    // for nerf while bench used nerf's 2e-3).
    EXPECT_EQ(t.options().lr, default_learning_rate(model));
    EXPECT_EQ(t.options().to_json(), b.options().to_json());
    EXPECT_EQ(resolve_training_config(t).json, resolve_training_config(b).json);
  }
}

}  // namespace
}  // namespace pleno::app
