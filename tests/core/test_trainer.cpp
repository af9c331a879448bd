// Training end to end on a small built-in scene: deterministic, learns, snapshots round-trip.
#include "core/trainer.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>

#include "core/dataset_io.h"
#include "core/error.h"
#include "core/evaluate.h"
#include "core/snapshot.h"
#include "core/thread_pool.h"

namespace pleno {
namespace {

std::shared_ptr<const Dataset> small_scene() {
  static std::shared_ptr<const Dataset> data =
      std::make_shared<const Dataset>(load_dataset("builtin:default?size=32&views=24&test_views=4&supersample=2"));
  return data;
}

TrainerOptions small_options() {
  TrainerOptions o;
  o.target_samples = 1 << 13;
  o.occupancy_resolution = 32;
  // A smaller hash table keeps the test fast; the recipe is otherwise the default.
  o.field_overrides = {{"grid", {{"log2_hashmap_size", 15}, {"n_levels", 8}, {"finest_resolution", 256}}}};
  o.seed = 3;
  return o;
}

TEST(Trainer, LearnsTheBuiltinScene) {
  Trainer t(small_scene(), small_options());
  double first = 0, last = 0;
  for (int i = 0; i < 300; ++i) {
    StepStats s = t.step();
    ASSERT_TRUE(std::isfinite(s.loss));
    if (i < 10) first += s.loss / 10;
    if (i >= 290) last += s.loss / 10;
  }
  EXPECT_LT(last, 0.35 * first);
  EvalResult er = evaluate(t.model(), *small_scene(), small_scene()->test);
  // Stated target for this configuration (measured ~24 dB); a broken gradient stays near 10 dB.
  EXPECT_GT(er.mean_psnr, 18.0) << "test PSNR after 300 steps";
  EXPECT_EQ(t.skipped_steps(), 0);
  // The grid has learnt where the empty space is.
  EXPECT_LT(t.model().grid().occupied_fraction(), 0.6);
}

TEST(Trainer, SameSeedSameParameters) {
  Trainer a(small_scene(), small_options()), b(small_scene(), small_options());
  for (int i = 0; i < 20; ++i) {
    a.step();
    b.step();
  }
  EXPECT_EQ(a.model().params(), b.model().params());
}

TEST(Trainer, SnapshotRendersIdenticallyAndResumes) {
  Trainer t(small_scene(), small_options());
  for (int i = 0; i < 40; ++i) t.step();
  Snapshot snap = t.snapshot();
  std::vector<uint8_t> bytes = serialize_snapshot(snap);
  Snapshot back = parse_snapshot(bytes.data(), bytes.size(), "mem");
  std::unique_ptr<NerfModel> m = model_from_snapshot(back);
  const View& v = small_scene()->test[0];
  RenderedImage a = t.model().render(v.intrinsics, v.c2w), b = m->render(v.intrinsics, v.c2w);
  EXPECT_EQ(a.rgb.data, b.rgb.data);
  EXPECT_EQ(a.depth, b.depth);
  // Resuming continues exactly where the original goes.
  Trainer resumed(small_scene(), back);
  EXPECT_EQ(resumed.steps(), 40);
  t.step();
  resumed.step();
  EXPECT_EQ(t.model().params(), resumed.model().params());
}

TEST(Trainer, SnapshotWithOtherParameterCountIsRefused) {
  Trainer t(small_scene(), small_options());
  Snapshot snap = t.snapshot();
  snap.params.pop_back();
  EXPECT_THROW(model_from_snapshot(snap), Error);
}

TEST(Trainer, BatchWhereEveryRayMissesTakesNoStep) {
  // Cameras looking away from the box: no ray enters it.
  auto data = std::make_shared<Dataset>(*small_scene());
  for (auto& v : data->train) {
    Pose p = v.c2w;
    p.col(2) = -p.col(2);  // flip the viewing direction (camera now looks away from the scene)
    p.col(0) = -p.col(0);
    v.c2w = p;
  }
  Trainer t(data, small_options());
  const std::vector<float> before = t.model().params();
  StepStats s = t.step();
  EXPECT_TRUE(std::isfinite(s.loss));
  EXPECT_EQ(s.samples, 0);
  EXPECT_TRUE(s.skipped);
  EXPECT_EQ(t.model().params(), before);
}

}  // namespace
}  // namespace pleno
