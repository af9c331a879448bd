// The render thread's progression decisions (ui/render_worker.h): levels of halving downscale
// down to full resolution, a restart on a camera change, a new model over a finished level or
// mid-pass, refinement and accumulation passes, then idle.
#include <gtest/gtest.h>

#include <vector>

#include "ui/render_worker.h"

namespace pleno::ui {
namespace {

RenderProgress at_level(double downscale, bool complete) {
  RenderProgress p;
  p.have_work = true;
  p.camera = 1;
  p.model = 1;
  p.downscale = downscale;
  p.complete = complete;
  return p;
}

TEST(RenderProgression, NothingRenderedYetStartsAView) {
  RenderProgress p;  // have_work false, ids 0
  EXPECT_EQ(plan_render_step(p, 0, 0, 8), RenderStep::kStartView);
  // A frame whose last render failed (have_work false) starts over even for the same ids.
  p = at_level(1.0, true);
  p.have_work = false;
  EXPECT_EQ(plan_render_step(p, 1, 1, 8), RenderStep::kStartView);
}

TEST(RenderProgression, CameraChangeRestartsWhateverTheStateIs) {
  for (bool complete : {false, true})
    for (double ds : {1.0, 4.0}) {
      RenderProgress p = at_level(ds, complete);
      p.refined = ds == 1.0 && complete;
      p.passes = 8;
      EXPECT_EQ(plan_render_step(p, 2, 1, 8), RenderStep::kStartView) << ds << " " << complete;
      // Also when the model changed at the same time: the camera wins.
      EXPECT_EQ(plan_render_step(p, 2, 2, 8), RenderStep::kStartView);
    }
}

TEST(RenderProgression, NewModelRedoesAFinishedLevelAndMarksAPassInProgress) {
  EXPECT_EQ(plan_render_step(at_level(4.0, true), 1, 2, 8), RenderStep::kRedoLevel);
  EXPECT_EQ(plan_render_step(at_level(1.0, true), 1, 2, 8), RenderStep::kRedoLevel);
  EXPECT_EQ(plan_render_step(at_level(4.0, false), 1, 2, 8), RenderStep::kModelMidPass);
  EXPECT_EQ(plan_render_step(at_level(1.0, false), 1, 2, 8), RenderStep::kModelMidPass);
}

TEST(RenderProgression, UnfinishedLevelContinues) {
  EXPECT_EQ(plan_render_step(at_level(8.0, false), 1, 1, 8), RenderStep::kContinue);
  RenderProgress p = at_level(1.0, false);
  p.refined = true;  // a jittered pass after the first refinement
  p.passes = 3;
  EXPECT_EQ(plan_render_step(p, 1, 1, 8), RenderStep::kContinue);
}

TEST(RenderProgression, FinishedCoarseLevelGoesFiner) {
  EXPECT_EQ(plan_render_step(at_level(2.0, true), 1, 1, 8), RenderStep::kNextLevel);
  EXPECT_EQ(plan_render_step(at_level(1.01, true), 1, 1, 8), RenderStep::kNextLevel);
}

TEST(RenderProgression, FullResolutionRefinesThenAccumulatesThenIdles) {
  RenderProgress p = at_level(1.0, true);
  EXPECT_EQ(plan_render_step(p, 1, 1, 4), RenderStep::kRefine);
  p.refined = true;
  for (p.passes = 1; p.passes < 4; ++p.passes) EXPECT_EQ(plan_render_step(p, 1, 1, 4), RenderStep::kNextPass) << p.passes;
  EXPECT_EQ(plan_render_step(p, 1, 1, 4), RenderStep::kIdle);
  p.passes = 5;
  EXPECT_EQ(plan_render_step(p, 1, 1, 4), RenderStep::kIdle);
}

TEST(RenderProgression, AccumulateBelowOneMeansOnePass) {
  RenderProgress p = at_level(1.0, true);
  p.refined = true;
  p.passes = 1;
  EXPECT_EQ(plan_render_step(p, 1, 1, 0), RenderStep::kIdle);
  EXPECT_EQ(plan_render_step(p, 1, 1, 1), RenderStep::kIdle);
  p.passes = 0;
  EXPECT_EQ(plan_render_step(p, 1, 1, 0), RenderStep::kNextPass);
}

TEST(RenderProgression, LevelsHalveDownToFullResolution) {
  std::vector<double> levels{8.0};
  while (levels.back() > 1.0) levels.push_back(next_downscale(levels.back()));
  EXPECT_EQ(levels, (std::vector<double>{8.0, 4.0, 2.0, 1.0}));
  // A half that would be within 1.4x of full resolution goes straight to it.
  EXPECT_DOUBLE_EQ(next_downscale(2.7), 1.0);
  EXPECT_DOUBLE_EQ(next_downscale(2.9), 1.45);
  EXPECT_DOUBLE_EQ(next_downscale(1.2), 1.0);
  EXPECT_DOUBLE_EQ(next_downscale(1.0), 1.0);
}

TEST(RenderProgression, FirstLevelTakesAboutTheTargetTime) {
  // 640 x 480 at 1e5 pixels per second in 1/15 s: 6,667 pixels, a downscale of sqrt(46.08).
  const double ds = first_downscale(640.0 * 480.0, 1e5, 1.0 / 15.0, 16);
  EXPECT_NEAR(ds, 6.788, 1e-3);
  EXPECT_NEAR(640.0 * 480.0 / (ds * ds) / 1e5, 1.0 / 15.0, 1e-9);
  EXPECT_DOUBLE_EQ(first_downscale(640.0 * 480.0, 1e9, 1.0 / 15.0, 16), 1.0);  // fast: full resolution
  EXPECT_DOUBLE_EQ(first_downscale(4096.0 * 4096.0, 1e3, 1.0 / 15.0, 16), 16.0);  // capped
}

}  // namespace
}  // namespace pleno::ui
