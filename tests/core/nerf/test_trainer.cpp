// Training end to end on a small built-in scene: deterministic, learns, snapshots round-trip.
#include "core/nerf/trainer.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>

#include "core/data/dataset_io.h"
#include "core/util/error.h"
#include "core/nerf/evaluate.h"
#include "core/camera/rays.h"
#include "core/nerf/snapshot.h"
#include "core/util/thread_pool.h"
#include "core/render/volume_renderer.h"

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
  o.field_overrides = {
      {"grid", {{"log2_hashmap_size", 15}, {"n_levels", 8}, {"n_features_per_level", 2}, {"finest_resolution", 256}}}};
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

TEST(Trainer, ErrorMapSelectionIsDeterministicAndChangesThePixels) {
  TrainerOptions o = small_options();
  o.error_map_resolution = 8;
  Trainer a(small_scene(), o), b(small_scene(), o), uniform(small_scene(), small_options());
  for (int i = 0; i < 30; ++i) {
    const StepStats s = a.step();
    ASSERT_TRUE(std::isfinite(s.loss));
    b.step();
    uniform.step();
  }
  EXPECT_EQ(a.model().params(), b.model().params());
  EXPECT_NE(a.model().params(), uniform.model().params());
  EXPECT_EQ(a.skipped_steps(), 0);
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

// Rendering stops marching a ray once it is opaque: the image is the one compositing every
// marched sample of every whole ray gives (composite_forward stops at the same sample), for
// fewer field evaluations.
TEST(Trainer, RenderWithEarlyTerminationEqualsWholeRays) {
  Trainer t(small_scene(), small_options());
  for (int i = 0; i < 200; ++i) t.step();
  const NerfModel& model = t.model();
  const View& v = small_scene()->test[1];
  for (int max_samples : {1024, 3}) {
    SCOPED_TRACE(max_samples);
    RenderOptions ro;
    ro.rays_per_batch = 97;                // many batches, and rounds of a few rays
    ro.max_samples_per_ray = max_samples;  // 3: fewer than a round's minimum steps
    ro.march_steps = model.march_steps();  // march_rays marches at the training step
    const RenderedImage img = model.render(v.intrinsics, v.c2w, ro);

    const int w = v.intrinsics.width, n = w * v.intrinsics.height;
    std::vector<Eigen::Vector3f> origins(n), dirs(n);
    for (int p = 0; p < n; ++p) {
      const Ray r = pixel_center_ray(v.intrinsics, v.c2w, p % w, p / w);
      origins[p] = r.origin;
      dirs[p] = r.direction;
    }
    const SampleBuffer m = model.march_rays(origins.data(), dirs.data(), nullptr, n, 0.0f, ro.max_samples_per_ray);
    std::vector<float> pos, sample_dirs;
    model.sample_inputs(m, origins.data(), dirs.data(), &pos, &sample_dirs);
    std::vector<float> sigma(m.n_samples()), rgb(m.n_samples() * 3);
    model.field().forward(pos.data(), sample_dirs.data(), m.n_samples(), model.params().data(), sigma.data(),
                          rgb.data(), false);
    CompositeOptions co;
    co.t_stop = ro.transmittance_stop;
    co.background = ro.background;
    const CompositeResult ref =
        composite(PackedSamples{n, m.offsets.data(), m.t0.data(), m.t1.data()}, sigma.data(), rgb.data(), co);
    double evaluated = 0, marched = 0;
    int opaque = 0;
    for (int p = 0; p < n; ++p) {
      for (int c = 0; c < 3; ++c) ASSERT_NEAR(img.rgb.data[p * 3 + c], ref.rgb[p * 3 + c], 1e-5) << "pixel " << p;
      ASSERT_NEAR(img.opacity[p], ref.opacity[p], 1e-5) << "pixel " << p;
      if (ref.opacity[p] > 0.5f) {
        ASSERT_NEAR(img.depth[p], ref.depth[p] / ref.opacity[p], 1e-4) << "pixel " << p;
      }
      // Every sample that counted was evaluated, and no sample the whole ray lacks.
      ASSERT_GE(img.samples[p], ref.n_composited[p]) << "pixel " << p;
      ASSERT_LE(img.samples[p], m.count(p)) << "pixel " << p;
      if (ref.opacity[p] > 0.999f) {
        ++opaque;
        evaluated += img.samples[p];
        marched += double(m.count(p));
      }
    }
    if (max_samples < 1024) continue;
    ASSERT_GT(opaque, n / 20) << "the test view should see opaque surfaces";
    // Over the opaque pixels: 35-45% fewer on trained lego.
    EXPECT_LT(evaluated, 0.9 * marched) << "opaque rays should stop early";
  }
}

// The marching step follows march_steps; a snapshot written before the option existed keeps the
// step it was trained with (instant-ngp's 1024), and a step count out of range is refused.
TEST(Trainer, MarchStepsSetTheStepAndOldSnapshotsKeepTheirs) {
  const double side = small_scene()->aabb.sizes().maxCoeff();
  TrainerOptions o = small_options();
  Trainer t(small_scene(), o);
  EXPECT_EQ(t.options().march_steps, NerfModel::kDefaultMarchSteps);
  EXPECT_FLOAT_EQ(t.model().step_size(), float(std::sqrt(3.0) / NerfModel::kDefaultMarchSteps * side));
  o.march_steps = 300;
  EXPECT_FLOAT_EQ(Trainer(small_scene(), o).model().step_size(), float(std::sqrt(3.0) / 300 * side));

  Snapshot snap = t.snapshot();
  EXPECT_FLOAT_EQ(model_from_snapshot(snap)->step_size(), t.model().step_size());
  snap.config["trainer"].erase("march_steps");
  EXPECT_FLOAT_EQ(model_from_snapshot(snap)->step_size(), float(std::sqrt(3.0) / 1024 * side));
  EXPECT_EQ(Trainer(small_scene(), snap).options().march_steps, NerfModel::kInstantNgpMarchSteps);

  // The occupancy threshold: the trainer's grid takes it, a snapshot keeps it, and a snapshot
  // from before the option keeps instant-ngp's 1%.
  TrainerOptions ot = small_options();
  ot.occupancy_threshold = 0.02f;
  ot.occupancy_early_steps = 0;
  Trainer tt(small_scene(), ot);
  EXPECT_FLOAT_EQ(tt.model().grid().threshold_cap(), 0.02f);
  Snapshot st = tt.snapshot();
  EXPECT_FLOAT_EQ(model_from_snapshot(st)->grid().threshold_cap(), 0.02f);
  for (const char* key : {"occupancy_threshold", "occupancy_threshold_early", "occupancy_early_steps"})
    st.config["trainer"].erase(key);
  EXPECT_FLOAT_EQ(model_from_snapshot(st)->grid().threshold_cap(), OccupancyGrid::kMaxThreshold);

  // A bad value is refused with an error naming the key.
  for (const auto& [key, bad] : {std::pair<std::string, double>{"occupancy_threshold", 0.0},
                                 {"occupancy_threshold_early", 1.5},
                                 {"occupancy_early_steps", -1},
                                 {"occupancy_every", 0},
                                 {"occupancy_every_late", 0},
                                 {"march_steps", 3},
                                 {"pixel_jitter", 1.5},
                                 {"pixel_jitter", -0.25},
                                 {"pixel_rays", 3},
                                 {"pixel_rays", -1}}) {
    nlohmann::json j = small_options().to_json();
    j[key] = bad;
    try {
      TrainerOptions::from_json(j);
      FAIL() << key << " " << bad << " accepted";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("trainer." + key), std::string::npos) << e.what();
    }
  }
}

// Each training ray passes within its share of the pixel around the pixel's centre (projected
// back into its view), the draws fill that share, and its target is that pixel's value on the
// ray's background. Snapshots from before the option trained anywhere in the pixel.
TEST(Trainer, TrainingRaysPassWithinTheirShareOfThePixelAroundItsCentre) {
  const auto data = small_scene();
  for (const float share : {0.0f, 0.25f, 1.0f}) {
    TrainerOptions o = small_options();
    o.pixel_jitter = share;
    const int n = 3000;
    const TrainingRays t = sample_training_rays(*data, o, n, 17, ErrorMap());
    double lo = 1, hi = 0;
    for (int r = 0; r < n; ++r) {
      const View& v = data->train[size_t(t.image[size_t(r)])];
      const Eigen::Vector3d p = (t.origins[size_t(r)] + 3.0f * t.dirs[size_t(r)]).cast<double>();
      Eigen::Vector2d px;
      ASSERT_TRUE(world_to_pixel(v.intrinsics, v.c2w, p, &px));
      const int x = int(std::floor(px.x())), y = int(std::floor(px.y()));
      for (const double f : {px.x() - x, px.y() - y}) lo = std::min(lo, f), hi = std::max(hi, f);
      const float alpha = v.value(x, y, 3);
      for (int c = 0; c < 3; ++c)
        ASSERT_NEAR(t.target[size_t(r)][c], v.value(x, y, c) * alpha + t.background[size_t(r)][c] * (1 - alpha), 1e-6)
            << "ray " << r << " share " << share;
    }
    EXPECT_GE(lo, 0.5 - share / 2 - 1e-4) << share;
    EXPECT_LE(hi, 0.5 + share / 2 + 1e-4) << share;
    EXPECT_LT(lo, 0.5 - 0.45 * share + 1e-4) << share;
    EXPECT_GT(hi, 0.5 + 0.45 * share - 1e-4) << share;
  }
  EXPECT_EQ(TrainerOptions::from_json(nlohmann::json::object()).pixel_jitter, 1.0f);
  EXPECT_EQ(TrainerOptions::from_json(small_options().to_json()).pixel_jitter, TrainerOptions().pixel_jitter);
}

// With 4 rays a pixel a pixel's rays are consecutive, share its view, target and background, and
// each passes anywhere through its own quarter of the pixel (cell j = (j % 2, j / 2)), whatever
// pixel_jitter says. Snapshots from before the option trained one ray a pixel.
TEST(Trainer, PixelRaysShareTheirPixelAndEachCrossesItsOwnCell) {
  const auto data = small_scene();
  TrainerOptions o = small_options();
  o.pixel_jitter = 0.25f;  // for single rays: several tile the whole pixel
  const int n = 4000;
  const TrainingRays t = sample_training_rays(*data, o, n, 23, ErrorMap(), 4);
  double lo[4] = {1, 1, 1, 1}, hi[4] = {0, 0, 0, 0};  // per cell, of the position within it (x and y)
  for (int p = 0; p < n / 4; ++p) {
    int px0 = -1, py0 = -1;
    for (int j = 0; j < 4; ++j) {
      const size_t r = size_t(p * 4 + j);
      ASSERT_EQ(t.image[r], t.image[size_t(p * 4)]);
      ASSERT_EQ(t.target[r], t.target[size_t(p * 4)]);
      ASSERT_EQ(t.background[r], t.background[size_t(p * 4)]);
      const View& v = data->train[size_t(t.image[r])];
      const Eigen::Vector3d w = (t.origins[r] + 3.0f * t.dirs[r]).cast<double>();
      Eigen::Vector2d px;
      ASSERT_TRUE(world_to_pixel(v.intrinsics, v.c2w, w, &px));
      const int x = int(std::floor(px.x())), y = int(std::floor(px.y()));
      if (j == 0) px0 = x, py0 = y;
      ASSERT_EQ(x, px0) << "pixel " << p << " ray " << j;
      ASSERT_EQ(y, py0) << "pixel " << p << " ray " << j;
      // Position within the ray's cell, in cell widths.
      const double cx = 2 * (px.x() - x) - j % 2, cy = 2 * (px.y() - y) - j / 2;
      for (const double f : {cx, cy}) lo[j] = std::min(lo[j], f), hi[j] = std::max(hi[j], f);
    }
  }
  for (int j = 0; j < 4; ++j) {
    EXPECT_GE(lo[j], -1e-3) << "cell " << j;
    EXPECT_LE(hi[j], 1 + 1e-3) << "cell " << j;
    EXPECT_LT(lo[j], 0.05) << "cell " << j;
    EXPECT_GT(hi[j], 0.95) << "cell " << j;
  }
  // A batch that does not divide into whole pixels is refused.
  EXPECT_THROW(sample_training_rays(*data, o, 4001, 23, ErrorMap(), 4), Error);
  o.pixel_rays = 4;
  EXPECT_EQ(TrainerOptions::from_json(nlohmann::json::object()).pixel_rays, 1);
  EXPECT_EQ(TrainerOptions::from_json(o.to_json()).pixel_rays, 4);
}

// Several rays a pixel start once the run has trained pixel_rays_epochs pixels per training
// pixel (renders follow), and a run resumed before that point switches at the same step.
TEST(Trainer, PixelRaysStartAfterTheirEpochsAlsoWhenResumed) {
  TrainerOptions o = small_options();
  o.pixel_rays = 4;
  o.pixel_rays_epochs = 3;
  const auto data = small_scene();
  int64_t train_pixels = 0;
  for (const View& v : data->train) train_pixels += int64_t(v.width()) * v.height();
  Trainer t(data, o);
  std::unique_ptr<Trainer> resumed;
  int64_t switched = -1;
  for (int i = 0; i < 400 && switched < 0; ++i) {
    const int64_t before = t.pixels_trained();
    const bool due = double(before) >= 3.0 * double(train_pixels);
    ASSERT_EQ(t.pixel_rays_now(), due ? 4 : 1) << "step " << i;
    ASSERT_EQ(t.model().render_pixel_rays(), due ? 4 : 1) << "step " << i;
    if (i == 5) {
      const Snapshot snap = t.snapshot();
      EXPECT_EQ(model_from_snapshot(snap)->render_pixel_rays(), 1);
      resumed = std::make_unique<Trainer>(data, snap);
    }
    const StepStats s = t.step();
    ASSERT_FALSE(s.skipped);
    EXPECT_EQ(t.pixels_trained() - before, due ? s.rays / 4 : s.rays) << "step " << i;
    if (due) {
      EXPECT_EQ(s.rays % 4, 0);
      switched = i;
    }
  }
  ASSERT_GT(switched, 6) << "the test needs the switch after the snapshot";
  for (int64_t i = 5; i <= switched; ++i) resumed->step();
  EXPECT_EQ(resumed->pixel_rays_now(), 4);
  EXPECT_EQ(resumed->pixels_trained(), t.pixels_trained());
  EXPECT_EQ(resumed->model().params(), t.model().params());
  EXPECT_EQ(model_from_snapshot(t.snapshot())->render_pixel_rays(), 4);
}

// The loss of pixels rendered with k rays: k = 1 is compute_loss and the squared error
// themselves; k = 4 compares the rays' means with the pixels' targets, and its ray gradient
// matches central differences of that loss (L2 and Huber).
TEST(Trainer, PixelMeanLossIsTheLossOfTheRaysMeansWithItsGradient) {
  const int np = 37, k = 4, n = np * k;
  std::vector<float> rgb(size_t(n) * 3), target(size_t(n) * 3);
  uint64_t state = 99;
  auto next = [&state] {
    state = state * 6364136223846793005ull + 1442695040888963407ull;
    return float(state >> 40) / float(1 << 24);
  };
  for (float& v : rgb) v = next();
  for (int p = 0; p < np; ++p)
    for (int c = 0; c < 3; ++c) {
      const float t = next();
      for (int j = 0; j < k; ++j) target[size_t(p * k + j) * 3 + c] = t;
    }
  for (const LossConfig cfg : {LossConfig{LossType::kL2, 0.1f}, LossConfig{LossType::kHuber, 0.1f}}) {
    std::vector<float> pix1(size_t(n) * 3), d1(size_t(n) * 3), dref(size_t(n) * 3);
    const PixelLoss one = pixel_mean_loss(cfg, rgb.data(), target.data(), n, 1, pix1.data(), d1.data());
    EXPECT_EQ(one.loss, compute_loss(cfg, rgb.data(), target.data(), n * 3, dref.data()));
    EXPECT_EQ(one.sq_err, mse(rgb.data(), target.data(), n * 3) * double(n * 3));
    EXPECT_EQ(d1, dref);
    EXPECT_EQ(pix1, rgb);

    std::vector<float> pix(size_t(np) * 3), d(size_t(n) * 3);
    const PixelLoss four = pixel_mean_loss(cfg, rgb.data(), target.data(), n, k, pix.data(), d.data());
    // Against the means computed here, and the loss of those.
    std::vector<float> mean(size_t(np) * 3), pt(size_t(np) * 3), unused(size_t(np) * 3);
    double sq = 0;
    for (int p = 0; p < np; ++p)
      for (int c = 0; c < 3; ++c) {
        double m = 0;
        for (int j = 0; j < k; ++j) m += rgb[size_t(p * k + j) * 3 + c];
        mean[size_t(p) * 3 + c] = float(m / k);
        pt[size_t(p) * 3 + c] = target[size_t(p * k) * 3 + c];
        ASSERT_NEAR(pix[size_t(p) * 3 + c], m / k, 1e-6);
        sq += (m / k - pt[size_t(p) * 3 + c]) * (m / k - pt[size_t(p) * 3 + c]);
      }
    EXPECT_NEAR(four.loss, compute_loss(cfg, mean.data(), pt.data(), np * 3, unused.data()), 1e-7);
    EXPECT_NEAR(four.sq_err, sq, 1e-5);
    const float h = 1e-3f;
    for (int i = 0; i < n * 3; i += 5) {
      std::vector<float> plus = rgb, minus = rgb, scratch_p(size_t(np) * 3), scratch_d(size_t(n) * 3);
      plus[size_t(i)] += h;
      minus[size_t(i)] -= h;
      const double lp = pixel_mean_loss(cfg, plus.data(), target.data(), n, k, scratch_p.data(), scratch_d.data()).loss;
      const double lm = pixel_mean_loss(cfg, minus.data(), target.data(), n, k, scratch_p.data(), scratch_d.data()).loss;
      ASSERT_NEAR(d[size_t(i)], (lp - lm) / (2 * h), 2e-6) << "ray value " << i;
    }
  }
}

// A field rendered with 4 rays a pixel is the mean of the four pinhole renders whose centres
// sit at the quarter-pixel offsets (the principal point moved by -+0.25 px); a model trained with
// 4 rays a pixel renders with 4, also from its snapshot; the nerf model refuses several. (Each
// ray's colour does not depend on how rays are grouped into marching rounds; the samples
// evaluated past a ray's termination do.)
TEST(Trainer, FourRaysAPixelRenderTheMeanOfTheFourQuarterPixelRenders) {
  TrainerOptions o = small_options();
  o.pixel_rays = 4;
  o.pixel_rays_epochs = 0;
  Trainer t(small_scene(), o);
  for (int i = 0; i < 60; ++i) ASSERT_FALSE(t.step().skipped);
  EXPECT_EQ(t.model().render_pixel_rays(), 4);
  const View& v = small_scene()->test[0];
  RenderOptions ro;
  ro.rays_per_batch = 301;  // a pixel's rays split over batches too
  const RenderedImage four = t.model().render(v.intrinsics, v.c2w, ro);
  ro.pixel_rays = 1;
  std::vector<RenderedImage> quarter;
  for (int j = 0; j < 4; ++j) {
    Intrinsics in = v.intrinsics;
    in.cx -= (j % 2 == 0 ? -0.25 : 0.25);
    in.cy -= (j / 2 == 0 ? -0.25 : 0.25);
    quarter.push_back(t.model().render(in, v.c2w, ro));
  }
  const size_t n = four.opacity.size();
  int differs = 0;
  for (size_t p = 0; p < n; ++p) {
    for (int c = 0; c < 3; ++c) {
      double m = 0;
      for (const RenderedImage& q : quarter) m += q.rgb.data[p * 3 + c] / 4.0;
      ASSERT_NEAR(four.rgb.data[p * 3 + c], m, 1e-5) << "pixel " << p;
      differs += std::fabs(quarter[0].rgb.data[p * 3 + c] - quarter[3].rgb.data[p * 3 + c]) > 1e-3f;
    }
    double op = 0, depth = 0;
    for (const RenderedImage& q : quarter) {
      op += q.opacity[p] / 4.0;
      if (q.opacity[p] > 0) depth += q.depth[p] * q.opacity[p] / 4.0;
    }
    ASSERT_NEAR(four.opacity[p], op, 1e-5) << "pixel " << p;
    ASSERT_GT(four.samples[p], 0.0f) << "pixel " << p;
    if (op > 0.5) ASSERT_NEAR(four.depth[p], depth / op, 1e-4) << "pixel " << p;
    if (op == 0) ASSERT_TRUE(std::isinf(four.depth[p])) << "pixel " << p;
  }
  EXPECT_GT(differs, 10) << "the quarter renders should differ (edges), or the test shows nothing";
  const Snapshot snap = t.snapshot();
  EXPECT_EQ(model_from_snapshot(snap)->render_pixel_rays(), 4);
  RenderOptions bad;
  bad.pixel_rays = 2;
  EXPECT_THROW(t.model().render(v.intrinsics, v.c2w, bad), Error);
  TrainerOptions nerf = o;
  nerf.model = "nerf";
  nerf.field_overrides = nlohmann::json::object();
  try {
    Trainer tn(small_scene(), nerf);
    FAIL() << "nerf with 4 rays a pixel accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("trainer.pixel_rays"), std::string::npos) << e.what();
  }
  // The default (0) is 4 rays a pixel for grid models and 1 for nerf.
  nerf.pixel_rays = 0;
  EXPECT_EQ(Trainer(small_scene(), nerf).options().pixel_rays, 1);
  TrainerOptions ngp = small_options();
  ngp.pixel_rays = 0;
  EXPECT_EQ(Trainer(small_scene(), ngp).options().pixel_rays, 4);
}

// The early occupancy threshold is the grid's cap through the refreshes of the first
// occupancy_early_steps steps, then the final one; a snapshot's grid gets the cap of its step.
TEST(Trainer, EarlyOccupancyThresholdHoldsForItsStepsThenTheFinalOne) {
  TrainerOptions o = small_options();
  o.occupancy_every = 4;
  o.occupancy_every_late = 4;
  o.occupancy_threshold = 0.02f;
  o.occupancy_threshold_early = 0.05f;
  o.occupancy_early_steps = 10;
  EXPECT_FLOAT_EQ(o.occupancy_threshold_at(0), 0.05f);
  EXPECT_FLOAT_EQ(o.occupancy_threshold_at(9), 0.05f);
  EXPECT_FLOAT_EQ(o.occupancy_threshold_at(10), 0.02f);
  Trainer t(small_scene(), o);
  EXPECT_FLOAT_EQ(t.model().grid().threshold_cap(), 0.05f);
  for (int i = 0; i < 8; ++i) t.step();  // refreshes after steps 4 and 8
  EXPECT_FLOAT_EQ(t.model().grid().threshold_cap(), 0.05f);
  EXPECT_FLOAT_EQ(model_from_snapshot(t.snapshot())->grid().threshold_cap(), 0.05f);
  EXPECT_FLOAT_EQ(Trainer(small_scene(), t.snapshot()).model().grid().threshold_cap(), 0.05f);
  for (int i = 0; i < 4; ++i) t.step();  // the refresh after step 12
  EXPECT_FLOAT_EQ(t.model().grid().threshold_cap(), 0.02f);
  EXPECT_FLOAT_EQ(model_from_snapshot(t.snapshot())->grid().threshold_cap(), 0.02f);
  // Without early steps the early value is never used; snapshots from before the options have
  // neither (instant-ngp's 1% from the start).
  o.occupancy_early_steps = 0;
  EXPECT_FLOAT_EQ(Trainer(small_scene(), o).model().grid().threshold_cap(), 0.02f);
  EXPECT_EQ(TrainerOptions::from_json(nlohmann::json::object()).occupancy_early_steps, 0);
}

// The grid is refreshed every occupancy_every steps for the first occupancy_early_steps steps,
// then every occupancy_every_late; snapshots from before the late interval keep the one interval.
TEST(Trainer, OccupancyRefreshesFollowTheEarlyThenTheLateInterval) {
  TrainerOptions o = small_options();
  o.occupancy_every = 4;
  o.occupancy_every_late = 6;
  o.occupancy_early_steps = 10;
  Trainer t(small_scene(), o);
  std::vector<int64_t> refreshed;
  for (int i = 0; i < 25; ++i) {
    const int before = t.model().grid().updates();
    t.step();
    if (t.model().grid().updates() != before) refreshed.push_back(t.steps());
  }
  EXPECT_EQ(refreshed, (std::vector<int64_t>{4, 8, 12, 18, 24}));
  nlohmann::json old = o.to_json();
  old.erase("occupancy_every_late");
  EXPECT_EQ(TrainerOptions::from_json(old).occupancy_every_late, 4);
  EXPECT_EQ(TrainerOptions::from_json(o.to_json()).occupancy_every_late, 6);
}

// Every pixel's centre ray of a view, with a deterministic jitter per pixel ((p * mul) % 100 / 100).
struct ViewRays {
  int n = 0;
  std::vector<Eigen::Vector3f> origins, dirs;
  std::vector<float> jitter;
};
ViewRays view_rays(const View& v, int mul) {
  ViewRays out;
  const int w = v.intrinsics.width;
  out.n = w * v.intrinsics.height;
  out.origins.resize(size_t(out.n));
  out.dirs.resize(size_t(out.n));
  out.jitter.resize(size_t(out.n));
  for (int p = 0; p < out.n; ++p) {
    const Ray r = pixel_center_ray(v.intrinsics, v.c2w, p % w, p / w);
    out.origins[size_t(p)] = r.origin;
    out.dirs[size_t(p)] = r.direction;
    out.jitter[size_t(p)] = float((p * mul) % 100) / 100.0f;
  }
  return out;
}

// Compaction: marching to opacity keeps exactly each ray's samples that compositing the whole
// march uses, and training on them gives the whole march's gradient.
TEST(Trainer, CompactedSamplesGiveTheWholeMarchsGradient) {
  Trainer t(small_scene(), small_options());
  for (int i = 0; i < 100; ++i) t.step();
  NerfModel model = t.model();  // a copy: march_to_opacity feeds the copy's grid
  const ViewRays rays = view_rays(small_scene()->train[2], 37);
  const int n = rays.n;
  const auto& origins = rays.origins;
  const auto& dirs = rays.dirs;
  const auto& jitter = rays.jitter;
  const float t_stop = 0.05f;  // rays of this young scene stop well inside it
  const SampleBuffer full = model.march_rays(origins.data(), dirs.data(), jitter.data(), n, 0.0f, 1024);
  std::vector<float> pos, sdir;
  model.sample_inputs(full, origins.data(), dirs.data(), &pos, &sdir);
  std::vector<float> cpos, cdir;
  UninitVector<float> cenc;
  std::vector<int64_t> crows;
  int64_t evaluated = 0;
  const SampleBuffer kept = model.march_to_opacity(origins.data(), dirs.data(), jitter.data(), n, 0.0f, 1024, t_stop,
                                                  0, &cpos, &cdir, &cenc, &crows, &evaluated, false);
  const Field& field = model.field();
  const float* params = model.params().data();
  // The gradient of 0.5 * |pred - 0.3|^2 over all rays, from the given samples.
  auto gradient = [&](const SampleBuffer& m, const std::vector<float>& p, const std::vector<float>& d,
                      std::vector<int32_t>* composited, const float* encoding = nullptr,
                      const int64_t* rows = nullptr) {
    const int64_t ns = m.n_samples();
    std::vector<float> sigma(ns), rgb(ns * 3), pred(n * 3), d_pred(n * 3), d_sigma(ns), d_rgb(ns * 3);
    auto ctx = field.forward_encoded(encoding, rows, p.data(), d.data(), nullptr, ns, params, sigma.data(), rgb.data(),
                                     true);
    const PackedSamples ps{n, m.offsets.data(), m.t0.data(), m.t1.data()};
    CompositeOptions co;
    co.t_stop = t_stop;
    CompositeOutputs out;
    out.rgb = pred.data();
    composited->resize(n);
    out.n_composited = composited->data();
    composite_forward(ps, sigma.data(), rgb.data(), co, out);
    for (int i = 0; i < n * 3; ++i) d_pred[i] = pred[i] - 0.3f;
    composite_backward(ps, sigma.data(), rgb.data(), co, d_pred.data(), nullptr, nullptr, d_sigma.data(), d_rgb.data());
    std::vector<float> g(field.n_params(), 0.0f);
    field.backward(ctx.get(), p.data(), d.data(), ns, params, d_sigma.data(), d_rgb.data(), g.data());
    return g;
  };
  std::vector<int32_t> composited_full, composited_kept;
  const std::vector<float> g_full = gradient(full, pos, sdir, &composited_full);
  const std::vector<float> g_kept = gradient(kept, cpos, cdir, &composited_kept);
  // The density pass's hash-grid features of the kept samples, reused by their forward, give
  // exactly the gradient the forward computes itself.
  ASSERT_GT(field.encoding_width(), 0);
  // The encodings are those of every evaluated sample, in evaluation order (rounds of rays);
  // each kept sample names its own row, no row twice.
  ASSERT_EQ(cenc.size(), size_t(evaluated) * size_t(field.encoding_width()));
  ASSERT_EQ(crows.size(), size_t(kept.n_samples()));
  EXPECT_GT(evaluated, kept.n_samples());
  std::vector<char> used(size_t(evaluated), 0);
  for (int64_t r : crows) {
    ASSERT_TRUE(r >= 0 && r < evaluated);
    EXPECT_FALSE(used[size_t(r)]) << "row " << r << " used twice";
    used[size_t(r)] = 1;
  }
  std::vector<int32_t> composited_enc;
  EXPECT_EQ(gradient(kept, cpos, cdir, &composited_enc, cenc.data(), crows.data()), g_kept);
  int64_t cut = 0;
  for (int r = 0; r < n; ++r) {
    ASSERT_EQ(kept.count(r), composited_full[r]) << "ray " << r;
    ASSERT_EQ(composited_kept[r], composited_full[r]) << "ray " << r;
    for (int s = 0; s < kept.count(r); ++s) {
      ASSERT_EQ(kept.t0[kept.offsets[r] + s], full.t0[full.offsets[r] + s]) << "ray " << r;
      ASSERT_EQ(kept.t1[kept.offsets[r] + s], full.t1[full.offsets[r] + s]) << "ray " << r;
    }
    cut += full.count(r) - kept.count(r);
  }
  ASSERT_GT(cut, full.n_samples() / 10) << "the test needs rays that stop early";
  EXPECT_LT(evaluated, full.n_samples()) << "marching to opacity should evaluate fewer samples";
  double scale = 0, diff = 0;
  for (size_t i = 0; i < g_full.size(); ++i) {
    scale = std::max(scale, double(std::fabs(g_full[i])));
    diff = std::max(diff, double(std::fabs(g_full[i] - g_kept[i])));
  }
  ASSERT_GT(scale, 0.0);
  EXPECT_LT(diff, 1e-4 * scale);
}

// The prefix rule itself, on hand-counted cases (the budget-march test below uses it as its
// oracle): the longest prefix whose counts add up to at most the budget, ray 0 in any case.
TEST(Trainer, RaysWithinBudgetIsTheLongestPrefixThatFits) {
  const std::vector<int> counts = {3, 4, 0, 5, 2};  // running totals 3, 7, 7, 12, 14
  auto within = [&](int64_t budget) {
    return rays_within_budget(int64_t(counts.size()), budget, [&](int64_t r) { return counts[size_t(r)]; });
  };
  EXPECT_EQ(within(0), 1);   // ray 0 even when it alone exceeds the budget
  EXPECT_EQ(within(2), 1);
  EXPECT_EQ(within(3), 1);
  EXPECT_EQ(within(6), 1);
  EXPECT_EQ(within(7), 3);   // the empty ray 2 fits with ray 1
  EXPECT_EQ(within(11), 3);
  EXPECT_EQ(within(12), 4);  // exactly at the budget fits
  EXPECT_EQ(within(13), 4);
  EXPECT_EQ(within(14), 5);
  EXPECT_EQ(within(100), 5);
  EXPECT_EQ(rays_within_budget(0, 10, [](int64_t) { return 1; }), 0);
}

// With a sample budget the rays that fit it (the prefix a training step keeps) come out exactly
// as without one, the first that cannot fit and those after it stop early, and the density pass
// evaluates less.
TEST(Trainer, MarchingToABudgetKeepsThePrefixThatFitsExact) {
  Trainer t(small_scene(), small_options());
  for (int i = 0; i < 100; ++i) t.step();
  const ViewRays rays = view_rays(small_scene()->train[1], 53);
  const int n = rays.n;
  const auto& origins = rays.origins;
  const auto& dirs = rays.dirs;
  const auto& jitter = rays.jitter;
  auto march = [&](int64_t budget, int64_t* evaluated, std::vector<float>* pos) {
    NerfModel model = t.model();
    std::vector<float> sdir;
    UninitVector<float> enc;
    std::vector<int64_t> rows;
    return model.march_to_opacity(origins.data(), dirs.data(), jitter.data(), n, 0.0f, 1024, 0.05f, budget, pos,
                                  &sdir, &enc, &rows, evaluated, false);
  };
  // The longest prefix of rays whose samples fit `budget` (at least one ray), as Trainer::step.
  auto fitting = [&](const SampleBuffer& m, int64_t budget) {
    return int(rays_within_budget(n, budget, [&](int64_t r) { return m.count(r); }));
  };
  int64_t ev_all = 0, ev_budget = 0;
  std::vector<float> pos_all, pos_budget;
  const SampleBuffer all = march(0, &ev_all, &pos_all);
  const int64_t budget = all.n_samples() / 3;
  const SampleBuffer cut = march(budget, &ev_budget, &pos_budget);
  const int k = fitting(all, budget);
  ASSERT_GT(k, 10);
  ASSERT_LT(k, n - 10) << "the test needs rays past the budget";
  EXPECT_EQ(fitting(cut, budget), k);
  for (int r = 0; r < k; ++r) {
    ASSERT_EQ(cut.count(r), all.count(r)) << "ray " << r;
    for (int s = 0; s < all.count(r); ++s) {
      const size_t a = size_t(all.offsets[r] + s), c = size_t(cut.offsets[r] + s);
      ASSERT_EQ(cut.t0[c], all.t0[a]) << "ray " << r;
      ASSERT_EQ(cut.t1[c], all.t1[a]) << "ray " << r;
      for (int j = 0; j < 3; ++j) ASSERT_EQ(pos_budget[3 * c + j], pos_all[3 * a + j]) << "ray " << r;
    }
  }
  for (int r = k; r < n; ++r) ASSERT_LE(cut.count(r), all.count(r)) << "ray " << r;
  EXPECT_LT(ev_budget, ev_all);
}

TEST(Trainer, LearningRateScheduleFollowsTheBudget) {
  TrainerOptions o;
  o.lr_warmup_steps = 10;
  o.lr_decay_start = 0.5f;
  o.lr_final_factor = 0.01f;
  o.lr_decay_min_step = 0;
  EXPECT_NEAR(o.lr_factor(0, 0.0), 0.01, 1e-12);   // warm-up starts at 1%
  EXPECT_NEAR(o.lr_factor(5, 0.0), 0.505, 1e-12);  // linear
  EXPECT_NEAR(o.lr_factor(10, 0.2), 1.0, 1e-12);
  EXPECT_NEAR(o.lr_factor(100, 0.5), 1.0, 1e-12);  // constant until the decay starts
  EXPECT_NEAR(o.lr_factor(100, 0.75), 0.1, 1e-7);  // exponential: halfway = sqrt(final)
  EXPECT_NEAR(o.lr_factor(100, 1.0), 0.01, 1e-7);
  EXPECT_NEAR(o.lr_factor(100, 3.0), 0.01, 1e-7);  // past the budget: stays at the end value
  // No decay before lr_decay_min_step, then the curve of the budget's progress.
  o.lr_decay_min_step = 1000;
  EXPECT_NEAR(o.lr_factor(999, 0.75), 1.0, 1e-12);
  EXPECT_NEAR(o.lr_factor(1000, 0.75), 0.1, 1e-7);
  EXPECT_NEAR(o.lr_factor(5000, 1.0), 0.01, 1e-7);
  // The defaults: a 2,000-step budget decays from step 1,000 to x0.1; 500 steps never decay.
  const TrainerOptions d;
  EXPECT_NEAR(d.lr_factor(999, 999.0 / 2000), 1.0, 1e-12);
  EXPECT_NEAR(d.lr_factor(1500, 0.75), std::sqrt(0.1), 1e-7);
  EXPECT_NEAR(d.lr_factor(1999, 1999.0 / 2000), 0.1, 1e-3);
  EXPECT_NEAR(d.lr_factor(499, 499.0 / 500), 1.0, 1e-12);

  // The trainer's progress follows its step budget.
  TrainerOptions s = small_options();
  s.budget_steps = 20;
  s.lr_final_factor = 0.1f;
  s.lr_decay_min_step = 0;
  Trainer t(small_scene(), s);
  EXPECT_NEAR(t.learning_rate(), 1e-2, 1e-9);
  for (int i = 0; i < 15; ++i) t.step();
  EXPECT_NEAR(t.progress(), 0.75, 1e-12);
  EXPECT_NEAR(t.learning_rate(), 1e-2 * std::sqrt(0.1), 1e-7);
  const StepStats last = t.step();
  EXPECT_NEAR(last.lr, 1e-2 * std::sqrt(0.1), 1e-7);  // the step reports the rate it used
  // A seconds budget: progress is the share of the seconds trained.
  TrainerOptions q = small_options();
  q.budget_seconds = 1e6;
  Trainer tq(small_scene(), q);
  tq.step();
  EXPECT_GT(tq.progress(), 0.0);
  EXPECT_NEAR(tq.progress(), tq.train_seconds() / 1e6, 1e-15);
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
