// The "nerf" model: the field's shape and config, hierarchical sampling (the inverse CDF follows
// the coarse weights' piecewise-constant pdf; samples ordered and inside the box), training on
// the built-in scene, and snapshots of the coarse + fine pair.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <set>

#include "core/data/dataset_io.h"
#include "core/util/error.h"
#include "core/nerf/evaluate.h"
#include "core/nerf/nerf_model.h"
#include "core/camera/rays.h"
#include "core/render/sampler.h"
#include "core/nerf/snapshot.h"
#include "core/nerf/trainer.h"
#include "core/camera/camera_path_generators.h"

namespace pleno {
namespace {

// A narrow nerf (same structure as the default: skip mid-trunk, view branch, coarse + fine)
// that trains in seconds.
nlohmann::json small_nerf_overrides() {
  return {{"position_encoding", {{"n_frequencies", 6}}},
          {"n_neurons", 32},
          {"n_layers", 4},
          {"skip_layer", 2},
          {"colour_neurons", 16},
          {"sampling", {{"n_coarse", 16}, {"n_fine", 32}}}};
}

nlohmann::json small_nerf_config() {
  nlohmann::json c = default_field_config("nerf");
  c.merge_patch(small_nerf_overrides());
  return c;
}

const Eigen::AlignedBox3d kBox(Eigen::Vector3d::Constant(-1.5), Eigen::Vector3d::Constant(1.5));

TEST(NerfField, DefaultIsThePapersNetwork) {
  std::unique_ptr<Field> f = make_field(default_field_config("nerf"));
  const nlohmann::json c = f->config();
  EXPECT_EQ(c["position_encoding"]["n_frequencies"], 10);
  EXPECT_EQ(c["direction_encoding"]["n_frequencies"], 4);
  EXPECT_EQ(c["sampling"]["n_coarse"], 64);
  EXPECT_EQ(c["sampling"]["n_fine"], 128);
  EXPECT_EQ(c["sampling"]["occupancy_grid"], false);
  EXPECT_EQ(f->sampling().n_coarse, 64);
  EXPECT_EQ(f->sampling().n_fine, 128);
  EXPECT_FLOAT_EQ(f->sampling().pdf_epsilon, 1e-5f);
  EXPECT_TRUE(f->view_dependent());
  // PE(pos) 3 + 60 (+1 bias) = 64; five 256 layers; skip input 256 + 64; three 256 layers; heads
  // 1 + 256; colour input 256 + 27 (+1) -> 128 -> 3.
  const size_t trunk_a = 64 * 256 + 4 * 256 * 256;
  const size_t trunk_b = 320 * 256 + 2 * 256 * 256 + 256 * 257;
  const size_t colour = 284 * 128 + 128 * 3;
  EXPECT_EQ(f->n_params(), trunk_a + trunk_b + colour);
  // The resolved config rebuilds the same field (what snapshots rely on).
  EXPECT_EQ(make_field(c)->config(), c);
}

TEST(NerfField, BadConfigNamesTheField) {
  auto expect_error = [](const nlohmann::json& patch, const std::string& field) {
    nlohmann::json c = default_field_config("nerf");
    c.merge_patch(patch);
    try {
      make_field(c);
      ADD_FAILURE() << "expected an error for " << patch.dump();
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(field), std::string::npos) << e.what();
    }
  };
  expect_error({{"skip_layer", 7}}, "skip_layer");
  expect_error({{"density_activation", "tanh"}}, "density_activation");
  expect_error({{"sampling", {{"occupancy_grid", true}}}}, "occupancy_grid");
  expect_error({{"n_neuron", 64}}, "n_neuron");
  expect_error({{"sampling", {{"n_fine", 0}}}}, "n_fine");
}

TEST(NerfModel, HoldsCoarseAndFineNetworksAndNoGrid) {
  NerfModel m(small_nerf_config(), kBox, 128);
  ASSERT_TRUE(m.hierarchical());
  const size_t n = m.field().n_params();
  EXPECT_EQ(m.params().size(), 2 * n);
  EXPECT_EQ(m.coarse_params(), m.params().data() + n);
  EXPECT_NE(std::vector<float>(m.params().begin(), m.params().begin() + long(n)),
            std::vector<float>(m.params().begin() + long(n), m.params().end()))
      << "coarse and fine networks start from different weights";
  // The optimiser's groups cover every parameter exactly once.
  std::vector<int> covered(m.params().size(), 0);
  for (const ParamGroup& g : m.param_groups())
    for (size_t i = g.offset; i < g.offset + g.size; ++i) ++covered[i];
  EXPECT_TRUE(std::all_of(covered.begin(), covered.end(), [](int c) { return c == 1; }));
  EXPECT_EQ(m.grid().resolution(), 1);
  // ngp keeps its single network and its grid.
  NerfModel ngp(default_field_config("ngp"), kBox, 32);
  EXPECT_FALSE(ngp.hierarchical());
  EXPECT_EQ(ngp.params().size(), ngp.field().n_params());
  EXPECT_EQ(ngp.coarse_params(), nullptr);
  EXPECT_EQ(ngp.grid().resolution(), 32);
}

// The grid's cells hold the optical thickness of instant-ngp's step (sqrt(3)/1024 of the box),
// whatever the march's step: the same field gives the same values, and so the same occupied
// cells, at 512 and at 1,024 march steps. (Measured with the march's own step, 512 steps kept
// cells half as dense as instant-ngp's threshold: scattered density-1 cells all over lego's box.)
TEST(NerfModel, OccupancyValuesDoNotDependOnTheMarchStep) {
  nlohmann::json cfg = default_field_config("ngp");
  cfg["grid"]["log2_hashmap_size"] = 12;
  NerfModel fine(cfg, kBox, 16, 1, SceneSpace{}, NerfModel::kInstantNgpMarchSteps);
  NerfModel coarse(cfg, kBox, 16, 1, SceneSpace{}, 512);
  ASSERT_FLOAT_EQ(coarse.step_size(), 2 * fine.step_size());
  EXPECT_FLOAT_EQ(coarse.reference_step_size(), fine.step_size());
  fine.init_params(3);
  coarse.init_params(3);
  ASSERT_EQ(fine.params(), coarse.params());
  fine.update_grid(7, 0.95f, 1.0f);
  coarse.update_grid(7, 0.95f, 1.0f);
  EXPECT_EQ(fine.grid().values(), coarse.grid().values());
  const float* v = coarse.grid().values().data();
  EXPECT_TRUE(std::any_of(v, v + coarse.grid().cell_count(), [](float x) { return x > 0; }));
}

// A model trained at 512 steps renders at instant-ngp's 1,024 by default, on the same lattice as
// a 1,024-step model with the same parameters and grid (so the same image), and at its own step
// when asked; a model trained at a finer step renders at that step.
TEST(NerfModel, RendersMarchAtLeastAtInstantNgpsStep) {
  nlohmann::json cfg = default_field_config("ngp");
  cfg["grid"]["log2_hashmap_size"] = 12;
  NerfModel coarse(cfg, kBox, 16, 1, SceneSpace{}, 512);
  NerfModel fine(cfg, kBox, 16, 1, SceneSpace{}, NerfModel::kInstantNgpMarchSteps);
  EXPECT_EQ(coarse.render_march_steps(), NerfModel::kInstantNgpMarchSteps);
  EXPECT_EQ(fine.render_march_steps(), NerfModel::kInstantNgpMarchSteps);
  EXPECT_EQ(NerfModel(cfg, kBox, 16, 1, SceneSpace{}, 2048).render_march_steps(), 2048);
  EXPECT_FLOAT_EQ(coarse.step_for(1024), fine.step_size());
  for (NerfModel* m : {&coarse, &fine}) {
    m->init_params(3);
    // Denser than the initial field, so that renders have something to show.
    m->update_grid(7, 0.95f, 1.0f);
  }
  ASSERT_EQ(coarse.grid().values(), fine.grid().values());
  Intrinsics intr;
  intr.width = intr.height = 24;
  intr.fx = intr.fy = 30;
  intr.cx = intr.cy = 12;
  const Pose c2w = look_at_pose({3.0, 2.0, 2.5}, Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitZ());
  const RenderedImage a = coarse.render(intr, c2w), b = fine.render(intr, c2w);
  RenderOptions own;
  own.march_steps = coarse.march_steps();
  const RenderedImage c = coarse.render(intr, c2w, own);
  double sa = 0, sb = 0, sc = 0;
  for (size_t p = 0; p < a.samples.size(); ++p) {
    ASSERT_EQ(a.samples[p], b.samples[p]) << "pixel " << p;
    for (int ch = 0; ch < 3; ++ch) ASSERT_FLOAT_EQ(a.rgb.data[p * 3 + ch], b.rgb.data[p * 3 + ch]) << "pixel " << p;
    sa += a.samples[p];
    sb += b.samples[p];
    sc += c.samples[p];
  }
  ASSERT_GT(sc, 0);
  // Half the step: about twice the samples (ray ends round either way).
  EXPECT_NEAR(sa / sc, 2.0, 0.2);
}

// Rays through the box from random origins outside it.
void random_rays(int n, uint64_t seed, std::vector<Eigen::Vector3f>* o, std::vector<Eigen::Vector3f>* d) {
  o->resize(size_t(n));
  d->resize(size_t(n));
  for (int r = 0; r < n; ++r) {
    const Eigen::Vector3f target(hash_uniform(seed, r, 0) - 0.5f, hash_uniform(seed, r, 1) - 0.5f,
                                 hash_uniform(seed, r, 2) - 0.5f);
    const float phi = 6.2831853f * hash_uniform(seed, r, 3), z = 2.0f * hash_uniform(seed, r, 4) - 1.0f;
    const Eigen::Vector3f u(std::sqrt(1 - z * z) * std::cos(phi), std::sqrt(1 - z * z) * std::sin(phi), z);
    (*o)[size_t(r)] = target - 4.0f * u;
    (*d)[size_t(r)] = u;
  }
}

TEST(HierarchicalSampling, SamplesAreOrderedInsideTheBoxAndCountedRight) {
  NerfModel m(small_nerf_config(), kBox);
  std::vector<Eigen::Vector3f> o, d;
  random_rays(200, 11, &o, &d);
  o[7] = Eigen::Vector3f(5, 5, 5);  // misses the box
  d[7] = Eigen::Vector3f(1, 0, 0);
  const Eigen::AlignedBox3f box = kBox.cast<float>();
  for (bool jitter : {false, true}) {
    const SampleBuffer c = m.coarse_samples(o.data(), d.data(), 200, 0.0f, jitter, 5);
    std::vector<float> w(size_t(c.n_samples()));
    for (size_t i = 0; i < w.size(); ++i) w[i] = hash_uniform(9, i, 0) < 0.2f ? hash_uniform(9, i, 1) : 0.0f;
    const SampleBuffer f = m.fine_samples(c, w.data(), jitter, 6);
    for (int r = 0; r < 200; ++r) {
      const RayInterval iv = intersect_aabb(o[size_t(r)], d[size_t(r)], box, 0.0f);
      if (r == 7) {
        EXPECT_EQ(c.count(r), 0);
        EXPECT_EQ(f.count(r), 0);
        continue;
      }
      ASSERT_EQ(c.count(r), 16);
      EXPECT_GT(f.count(r), 16 + 32 - 4) << "coincident positions are rare";
      EXPECT_LE(f.count(r), 16 + 32);
      for (const SampleBuffer* s : {&c, &f}) {
        const int64_t b = s->offsets[size_t(r)], e = s->offsets[size_t(r) + 1];
        EXPECT_EQ(s->t0[size_t(b)], iv.t_near);
        EXPECT_EQ(s->t1[size_t(e - 1)], iv.t_far);
        for (int64_t i = b; i < e; ++i) {
          EXPECT_LT(s->t0[size_t(i)], s->t1[size_t(i)]);
          EXPECT_GE(s->t[size_t(i)], s->t0[size_t(i)]);
          EXPECT_LE(s->t[size_t(i)], s->t1[size_t(i)]);
          if (i + 1 < e) {
            EXPECT_EQ(s->t1[size_t(i)], s->t0[size_t(i + 1)]) << "segments tile the interval";
          }
        }
      }
      // Every coarse boundary is kept (the fine set merges the coarse samples).
      std::set<float> fine_bounds(f.t0.begin() + f.offsets[size_t(r)], f.t0.begin() + f.offsets[size_t(r) + 1]);
      for (int64_t i = c.offsets[size_t(r)]; i < c.offsets[size_t(r) + 1]; ++i)
        EXPECT_TRUE(fine_bounds.count(c.t0[size_t(i)])) << "coarse boundary " << i;
    }
  }
}

// The fine positions of many identical rays (jittered, fixed seed) against the pdf of the
// coarse weights + epsilon, piecewise constant over the coarse segments: the pooled empirical
// CDF (Kolmogorov-Smirnov distance) and the share falling in each coarse segment.
TEST(HierarchicalSampling, InverseCdfFollowsThePiecewiseConstantPdf) {
  NerfModel m(small_nerf_config(), kBox);
  const int n_rays = 400, n_c = 16, n_f = 32;
  std::vector<Eigen::Vector3f> o(n_rays, Eigen::Vector3f(-4.0f, 0.1f, 0.2f)), d(n_rays, Eigen::Vector3f(1, 0, 0));
  const SampleBuffer c = m.coarse_samples(o.data(), d.data(), n_rays, 0.0f, false, 0);
  // Weights of one ray: two bumps and empty space (exactly zero: epsilon keeps it reachable).
  const float w1[n_c] = {0, 0, 0.05f, 0.3f, 0.1f, 0, 0, 0, 0, 0, 0.02f, 0.2f, 0.2f, 0.02f, 0, 0};
  std::vector<float> w(size_t(c.n_samples()));
  for (int r = 0; r < n_rays; ++r)
    for (int i = 0; i < n_c; ++i) w[size_t(r * n_c + i)] = w1[i];
  const float eps = 1e-5f;
  double total = 0;
  for (float v : w1) total += double(v) + eps;
  const float t_near = c.t0[0], t_far = c.t1[size_t(n_c - 1)];
  auto cdf = [&](double t) {  // the pdf's CDF at world t
    double acc = 0;
    for (int i = 0; i < n_c; ++i) {
      const double a = c.t0[size_t(i)], b = c.t1[size_t(i)], mass = (double(w1[i]) + eps) / total;
      if (t >= b)
        acc += mass;
      else if (t > a)
        acc += mass * (t - a) / (b - a);
    }
    return acc;
  };

  const SampleBuffer f = m.fine_samples(c, w.data(), true, 1234);
  const std::set<float> coarse_bounds(c.t0.begin(), c.t0.begin() + n_c);
  std::vector<double> pos;
  std::vector<double> per_segment(n_c, 0.0);
  for (int r = 0; r < n_rays; ++r)
    for (int64_t i = f.offsets[size_t(r)]; i < f.offsets[size_t(r) + 1]; ++i) {
      const float t = f.t0[size_t(i)];
      if (coarse_bounds.count(t)) continue;  // a coarse boundary, not a drawn position
      ASSERT_GT(t, t_near);
      ASSERT_LT(t, t_far);
      pos.push_back(t);
      const int seg = int(std::upper_bound(c.t0.begin(), c.t0.begin() + n_c, t) - c.t0.begin()) - 1;
      per_segment[size_t(seg)] += 1.0;
    }
  ASSERT_GT(pos.size(), size_t(0.95 * n_rays * n_f));
  std::sort(pos.begin(), pos.end());
  double ks = 0;
  for (size_t k = 0; k < pos.size(); ++k) {
    const double F = cdf(pos[k]);
    ks = std::max({ks, std::abs(F - double(k) / pos.size()), std::abs(F - double(k + 1) / pos.size())});
  }
  // An i.i.d. sample of this size exceeds 0.0086 with probability 1e-3; stratification only lowers it.
  EXPECT_LT(ks, 0.0086);
  for (int i = 0; i < n_c; ++i) {
    const double expected = (double(w1[i]) + eps) / total * n_rays * n_f;
    EXPECT_NEAR(per_segment[size_t(i)], expected, 0.02 * n_rays * n_f + 3 * std::sqrt(expected)) << "segment " << i;
  }
  // Segments with zero weight get (almost) nothing: epsilon, not a uniform share.
  EXPECT_LT(per_segment[6] + per_segment[7] + per_segment[8], 0.01 * n_rays * n_f);

  // Rendering (no jitter) places the positions at the (j + 0.5) / n_fine quantiles exactly.
  const SampleBuffer det = m.fine_samples(c, w.data(), false, 0);
  std::vector<double> q;
  for (int64_t i = det.offsets[0]; i < det.offsets[1]; ++i)
    if (!coarse_bounds.count(det.t0[size_t(i)])) q.push_back(cdf(det.t0[size_t(i)]));
  ASSERT_EQ(q.size(), size_t(n_f));
  for (int j = 0; j < n_f; ++j) EXPECT_NEAR(q[size_t(j)], (j + 0.5) / n_f, 1e-4) << j;
}

std::shared_ptr<const Dataset> small_scene() {
  static std::shared_ptr<const Dataset> data =
      std::make_shared<const Dataset>(load_dataset("builtin:default?size=32&views=24&test_views=4&supersample=2"));
  return data;
}

TrainerOptions small_nerf_options() {
  TrainerOptions o;
  o.model = "nerf";
  o.field_overrides = small_nerf_overrides();
  o.target_samples = 128 * 48;  // 128 rays of 16 + 32 samples
  o.lr = 5e-3f;                 // the narrow net takes a larger step than the paper's 5e-4
  o.seed = 2;
  return o;
}

TEST(NerfTrainer, LearnsTheBuiltinScene) {
  Trainer t(small_scene(), small_nerf_options());
  EXPECT_FLOAT_EQ(t.options().lr, 5e-3f);
  double first = 0, last = 0;
  for (int i = 0; i < 200; ++i) {
    StepStats s = t.step();
    ASSERT_TRUE(std::isfinite(s.loss));
    ASSERT_EQ(s.rays, 128);
    // Each ray: 16 coarse evaluations + up to 48 fine ones (rays that miss the box: none).
    ASSERT_LE(s.samples, 128 * 64);
    if (i < 10) first += s.loss / 10;
    if (i >= 190) last += s.loss / 10;
  }
  EXPECT_LT(last, 0.5 * first);
  EXPECT_EQ(t.skipped_steps(), 0);
  EXPECT_EQ(t.model().grid().updates(), 0) << "nerf has no occupancy grid to update";
  EvalResult er = evaluate(t.model(), *small_scene(), small_scene()->test);
  // Stated target for this configuration (measured 19.3 dB; the untrained model renders 11.7 dB).
  EXPECT_GT(er.mean_psnr, 17.0) << "test PSNR after 200 steps";
}

TEST(Evaluate, MaxViewsSpreadsTheViewsEvenly) {
  EXPECT_EQ(spread_selection(200, 20), (std::vector<size_t>{0, 10, 20, 30, 40, 50, 60, 70, 80, 90, 100, 110, 120, 130,
                                                            140, 150, 160, 170, 180, 190}));
  EXPECT_EQ(spread_selection(10, 4), (std::vector<size_t>{0, 2, 5, 7}));
  EXPECT_EQ(spread_selection(3, 0), (std::vector<size_t>{0, 1, 2}));
  EXPECT_EQ(spread_selection(3, 7), (std::vector<size_t>{0, 1, 2}));
  EXPECT_TRUE(spread_selection(0, 5).empty());
  // evaluate_views scores exactly those views, in that order.
  const Dataset& d = *small_scene();
  ASSERT_EQ(d.train.size(), 24u);
  EvalOptions o;
  o.max_views = 5;
  std::vector<std::string> rendered;
  const EvalResult r = evaluate_views(d, d.train, o, [&](const View& v) {
    rendered.push_back(v.name);
    EvalRender out;
    out.rgb = ground_truth_rgb(v, d.background);
    return out;
  });
  const std::vector<size_t> want = spread_selection(24, 5);
  ASSERT_EQ(r.views.size(), want.size());
  for (size_t i = 0; i < want.size(); ++i) {
    EXPECT_EQ(r.views[i].name, d.train[want[i]].name);
    EXPECT_EQ(rendered[i], d.train[want[i]].name);
  }
  EXPECT_NE(d.train[want[1]].name, d.train[1].name);
  EXPECT_DOUBLE_EQ(r.mean_psnr, 100.0);  // the ground truth itself (capped)
}

TEST(NerfTrainer, LearningRateDefaultsPerModel) {
  TrainerOptions o = small_nerf_options();
  o.lr = 0;
  EXPECT_FLOAT_EQ(Trainer(small_scene(), o).options().lr, 2e-3f);
  TrainerOptions ngp;
  ngp.occupancy_resolution = 16;
  ngp.field_overrides = {{"grid", {{"log2_hashmap_size", 10}, {"n_levels", 2}}}};
  EXPECT_FLOAT_EQ(Trainer(small_scene(), ngp).options().lr, 1e-2f);
}

TEST(NerfTrainer, SnapshotRendersIdenticallyAndResumes) {
  Trainer t(small_scene(), small_nerf_options());
  for (int i = 0; i < 5; ++i) t.step();
  Snapshot snap = t.snapshot();
  std::vector<uint8_t> bytes = serialize_snapshot(snap);
  Snapshot back = parse_snapshot(bytes.data(), bytes.size(), "mem");
  std::unique_ptr<NerfModel> m = model_from_snapshot(back);
  ASSERT_TRUE(m->hierarchical());
  const View& v = small_scene()->test[0];
  RenderedImage a = t.model().render(v.intrinsics, v.c2w), b = m->render(v.intrinsics, v.c2w);
  EXPECT_EQ(a.rgb.data, b.rgb.data);
  EXPECT_EQ(a.depth, b.depth);
  EXPECT_EQ(a.samples, b.samples);
  // Pixels that see the box spend 16 coarse + up to 48 fine evaluations.
  const float most = *std::max_element(a.samples.begin(), a.samples.end());
  EXPECT_GT(most, 16 + 40);
  EXPECT_LE(most, 16 + 48);
  Trainer resumed(small_scene(), back);
  EXPECT_EQ(resumed.steps(), 5);
  t.step();
  resumed.step();
  EXPECT_EQ(t.model().params(), resumed.model().params());
}

}  // namespace
}  // namespace pleno
