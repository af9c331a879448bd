#include "core/nerf/resolved_config.h"

#include <gtest/gtest.h>

#include <memory>
#include <string>

#include "core/data/dataset_io.h"
#include "core/nerf/trainer.h"

namespace pleno {
namespace {

bool has_line(const ResolvedConfig& r, const std::string& start) {
  for (const std::string& l : r.lines)
    if (l.rfind(start, 0) == 0) return true;
  return false;
}

std::shared_ptr<const Dataset> tiny_builtin() {
  return std::make_shared<const Dataset>(load_dataset("builtin:default?size=16&views=4&test_views=1&supersample=1"));
}

TEST(ResolvedConfig, BoundedRgbaPinholeSceneLeavesOutLensAndCascades) {
  TrainerOptions o;
  o.target_samples = 1 << 12;
  const Trainer t(tiny_builtin(), o);
  const ResolvedConfig r = resolve_training_config(t);
  EXPECT_TRUE(has_line(r, "lens distortion: left out"));
  EXPECT_TRUE(has_line(r, "random background: used"));
  EXPECT_TRUE(has_line(r, "view dependence: used"));
  EXPECT_EQ(r.json["occupancy"]["cascades"], 1);
  EXPECT_EQ(r.json["random_background"], true);
  EXPECT_EQ(r.json["dataset"]["camera_models"]["pinhole"], 5);
  // Floats print as written, not as their double expansion.
  EXPECT_EQ(r.json["optimiser"]["lr"].dump(), "0.01");
}

TEST(ResolvedConfig, ReportsDistortionOpaquePhotosAndViewDependenceOff) {
  auto data = std::make_shared<Dataset>(*tiny_builtin());
  for (View& v : data->train) {
    // Opaque RGB photos through a lens.
    ImageU8 rgb(v.width(), v.height(), 3);
    for (int y = 0; y < v.height(); ++y)
      for (int x = 0; x < v.width(); ++x)
        for (int c = 0; c < 3; ++c) rgb.at(x, y, c) = v.image_u8.empty() ? 128 : v.image_u8.at(x, y, c);
    v.image_u8 = rgb;
    v.image_f = ImageF();
    v.intrinsics.model = CameraModel::kOpenCV;
    v.intrinsics.distortion.k1 = 0.01;
  }
  data->test.clear();
  TrainerOptions o;
  o.target_samples = 1 << 12;
  o.field_overrides = {{"view_dependent", false}};
  const Trainer t(data, o);
  const ResolvedConfig r = resolve_training_config(t);
  EXPECT_TRUE(has_line(r, "lens distortion: used for 4 of 4 views"));
  EXPECT_TRUE(has_line(r, "random background: left out"));
  EXPECT_TRUE(has_line(r, "view dependence: left out"));
  EXPECT_EQ(r.json["random_background"], false);
  EXPECT_EQ(r.json["dataset"]["camera_models"]["opencv"], 4);
}

TEST(ResolvedConfig, HierarchicalModelSaysItSamplesWithoutAGrid) {
  TrainerOptions o;
  o.model = "nerf";
  o.target_samples = 1 << 12;
  const Trainer t(tiny_builtin(), o);
  const ResolvedConfig r = resolve_training_config(t);
  EXPECT_TRUE(has_line(r, "sampling: hierarchical, 64 coarse"));
  EXPECT_FALSE(has_line(r, "occupancy grid:"));
  EXPECT_EQ(r.json["sampling"]["n_fine"], 128);
  // 2^12 samples / (64 + 128) per ray.
  EXPECT_EQ(r.json["batch"]["rays"], 21);
  EXPECT_EQ(r.json["batch"]["network_evaluations_per_ray"], 2 * 64 + 128);
  EXPECT_FALSE(r.json.contains("occupancy"));
}

}  // namespace
}  // namespace pleno
