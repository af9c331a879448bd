// The per-image appearance embedding (core/nerf/appearance_choice.h, the ngp field's
// "appearance_embedding"): off is the field without it, the fast paths see the conditioning,
// the trainer learns one embedding per exposure and renders the mean, snapshots keep it.
#include <gtest/gtest.h>

#include <cmath>
#include <memory>
#include <random>

#include "core/camera/rays.h"
#include "core/data/dataset_io.h"
#include "core/nerf/appearance_choice.h"
#include "core/nerf/field.h"
#include "core/nerf/resolved_config.h"
#include "core/nerf/snapshot.h"
#include "core/nerf/trainer.h"
#include "core/render/volume_renderer.h"
#include "core/util/error.h"

namespace pleno {
namespace {

nlohmann::json small_ngp(int dim, int n_images) {
  nlohmann::json c = ngp_default_config();
  c.merge_patch({{"grid", {{"n_levels", 4}, {"log2_hashmap_size", 10}, {"finest_resolution", 64}}}});
  if (dim >= 0) c["appearance_embedding"] = {{"dim", dim}, {"n_images", n_images}};
  else c.erase("appearance_embedding");  // a config from before the embedding existed
  return c;
}

struct Points {
  std::vector<float> pos, dir;
  std::vector<int32_t> image;
};

Points random_points(int64_t n, int n_images) {
  Points p;
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  for (int64_t i = 0; i < n; ++i) {
    for (int a = 0; a < 3; ++a) p.pos.push_back(u(rng));
    Eigen::Vector3f d(u(rng) - 0.5f, u(rng) - 0.5f, u(rng) - 0.5f);
    d.normalize();
    for (int a = 0; a < 3; ++a) p.dir.push_back(d[a]);
    p.image.push_back(int32_t(rng() % uint64_t(std::max(1, n_images))));
  }
  return p;
}

// Off (dim 0, or a config without the key) is exactly the field without the embedding: the same
// parameters and, for any conditioning, the same outputs and gradients bit for bit.
TEST(AppearanceEmbedding, OffIsTheFieldWithoutIt) {
  auto old_field = make_field(small_ngp(-1, 0)), off = make_field(small_ngp(0, 7));
  ASSERT_EQ(old_field->n_params(), off->n_params());
  EXPECT_FALSE(off->conditioning().uses_image());
  EXPECT_EQ(off->config()["appearance_embedding"]["dim"], 0);
  std::vector<float> params(off->n_params());
  off->init_params(params.data(), 5);
  std::vector<float> params_old(old_field->n_params());
  old_field->init_params(params_old.data(), 5);
  EXPECT_EQ(params, params_old);
  const int64_t n = 300;
  Points p = random_points(n, 7);
  std::vector<float> s1(n), c1(n * 3), s2(n), c2(n * 3);
  auto ctx1 = old_field->forward(p.pos.data(), p.dir.data(), n, params.data(), s1.data(), c1.data(), true);
  SampleConditioning cond;
  cond.image = p.image.data();
  auto ctx2 = off->forward_encoded(nullptr, nullptr, p.pos.data(), p.dir.data(), &cond, n, params.data(), s2.data(),
                                   c2.data(), true);
  EXPECT_EQ(s1, s2);
  EXPECT_EQ(c1, c2);
  std::vector<float> ds(n, 0.3f), dc(n * 3, -0.2f), g1(params.size(), 0.0f), g2(params.size(), 0.0f);
  old_field->backward(ctx1.get(), p.pos.data(), p.dir.data(), n, params.data(), ds.data(), dc.data(), g1.data());
  off->backward(ctx2.get(), p.pos.data(), p.dir.data(), n, params.data(), ds.data(), dc.data(), g2.data());
  EXPECT_EQ(g1, g2);
}

// The compaction pass's encoding reuse (density_encoded -> forward_encoded) with each sample's
// image gives the same outputs and gradient as the plain conditioned forward; without an image
// the field renders the mean embedding.
TEST(AppearanceEmbedding, EncodedForwardTakesTheConditioningAndNoImageIsTheMean) {
  const int n_images = 5, dim = 8;
  auto f = make_field(small_ngp(dim, n_images));
  ASSERT_TRUE(f->conditioning().uses_image());
  EXPECT_EQ(f->conditioning().n_images, n_images);
  std::vector<float> params(f->n_params());
  f->init_params(params.data(), 9);
  std::mt19937_64 rng(3);
  std::normal_distribution<float> noise(0.0f, 1.0f);
  const size_t table = f->n_params() - size_t(n_images * dim);
  for (size_t i = table; i < params.size(); ++i) params[i] = noise(rng);  // distinct embeddings
  const int64_t n = 500;
  Points p = random_points(n, n_images);
  SampleConditioning cond;
  cond.image = p.image.data();
  std::vector<float> enc(size_t(n) * f->encoding_width()), sig0(n);
  f->density_encoded(p.pos.data(), n, params.data(), sig0.data(), enc.data());
  std::vector<float> s1(n), c1(n * 3), s2(n), c2(n * 3);
  auto ctx1 = f->forward_encoded(nullptr, nullptr, p.pos.data(), p.dir.data(), &cond, n, params.data(), s1.data(),
                                 c1.data(), true);
  auto ctx2 = f->forward_encoded(enc.data(), nullptr, p.pos.data(), p.dir.data(), &cond, n, params.data(), s2.data(),
                                 c2.data(), true);
  EXPECT_EQ(s1, s2);
  EXPECT_EQ(c1, c2);
  EXPECT_EQ(s1, sig0);  // the embedding is a colour input only
  std::vector<float> ds(n, 0.1f), dc(n * 3, 0.25f), g1(params.size(), 0.0f), g2(params.size(), 0.0f);
  f->backward(ctx1.get(), p.pos.data(), p.dir.data(), n, params.data(), ds.data(), dc.data(), g1.data());
  f->backward(ctx2.get(), p.pos.data(), p.dir.data(), n, params.data(), ds.data(), dc.data(), g2.data());
  EXPECT_EQ(g1, g2);
  // Only images that have samples get a gradient: a conditioning without image 0.
  std::vector<int32_t> no_zero(p.image);
  for (int32_t& k : no_zero) k = 1 + k % (n_images - 1);
  cond.image = no_zero.data();
  std::vector<float> g3(params.size(), 0.0f);
  auto ctx3 = f->forward_encoded(nullptr, nullptr, p.pos.data(), p.dir.data(), &cond, n, params.data(), s1.data(),
                                 c1.data(), true);
  f->backward(ctx3.get(), p.pos.data(), p.dir.data(), n, params.data(), ds.data(), dc.data(), g3.data());
  for (int c = 0; c < dim; ++c) EXPECT_EQ(g3[table + size_t(c)], 0.0f);
  // Without an image: the same as every sample given an image whose embedding is the mean.
  std::vector<float> mean_params = params;
  for (int c = 0; c < dim; ++c) {
    double m = 0;
    for (int k = 0; k < n_images; ++k) m += params[table + size_t(k * dim + c)];
    mean_params[table + size_t(c)] = float(m / n_images);  // image 0 := the mean
  }
  std::vector<int32_t> zeros(size_t(n), 0);
  cond.image = zeros.data();
  f->forward(p.pos.data(), p.dir.data(), n, params.data(), s1.data(), c1.data(), false);
  f->forward_encoded(nullptr, nullptr, p.pos.data(), p.dir.data(), &cond, n, mean_params.data(), s2.data(), c2.data(),
                     false);
  for (size_t i = 0; i < c1.size(); ++i) EXPECT_NEAR(c1[i], c2[i], 1e-6) << i;
  // An index outside the table is refused, not read out of bounds.
  zeros[7] = n_images;
  EXPECT_THROW(f->forward_encoded(nullptr, nullptr, p.pos.data(), p.dir.data(), &cond, n, params.data(), s2.data(),
                                  c2.data(), false),
               Error);
}

TEST(AppearanceEmbedding, ConditioningBufferRepeatsEachRaysValue) {
  const int32_t per_ray[3] = {4, 0, 2};
  const int64_t offsets[4] = {10, 12, 12, 15};  // a chunk starting at sample 10; ray 1 empty
  ConditioningBuffer b;
  SampleConditioning in;
  in.image = per_ray;
  const SampleConditioning out = b.expand(in, offsets, 3);
  ASSERT_NE(out.image, nullptr);
  EXPECT_EQ(std::vector<int32_t>(out.image, out.image + 5), (std::vector<int32_t>{4, 4, 2, 2, 2}));
  EXPECT_EQ(b.expand(SampleConditioning{}, offsets, 3).image, nullptr);
}

std::shared_ptr<const Dataset> builtin(int size, int views) {
  return std::make_shared<const Dataset>(load_dataset("builtin:default?size=" + std::to_string(size) +
                                                      "&views=" + std::to_string(views) + "&test_views=2&supersample=1"));
}

// The views composited on black as opaque RGB photos, colour scaled by gain.
View as_photo(const View& v, float gain) {
  View o = v;
  ImageF rgb(v.width(), v.height(), 3);
  for (int y = 0; y < v.height(); ++y)
    for (int x = 0; x < v.width(); ++x) {
      const float a = v.channels() == 4 ? v.value(x, y, 3) : 1.0f;
      for (int c = 0; c < 3; ++c) rgb.at(x, y, c) = gain * v.value(x, y, c) * a;
    }
  o.image_u8 = ImageU8();
  o.image_f = rgb;
  return o;
}

// Auto is off everywhere for now (it measured worse on the fox), each time with its reason;
// an explicit width turns it on, and the resolved configuration says which.
TEST(AppearanceEmbedding, AutoDecidesWithAReasonAndAnExplicitWidthTurnsItOn) {
  auto rgba = builtin(16, 4);
  auto photos = std::make_shared<Dataset>(*rgba);
  for (View& v : photos->train) v = as_photo(v, 1.0f);
  for (View& v : photos->test) v = as_photo(v, 1.0f);
  EXPECT_EQ(choose_appearance(*rgba, -1, true).dim, 0);
  EXPECT_NE(choose_appearance(*rgba, -1, true).reason.find("alpha"), std::string::npos);
  const AppearanceChoice photo_auto = choose_appearance(*photos, -1, true);
  EXPECT_EQ(photo_auto.dim, 0);
  EXPECT_NE(photo_auto.reason.find("fox"), std::string::npos) << "the measurement behind the default";
  const AppearanceChoice on = choose_appearance(*photos, kMeasuredAppearanceDim, true);
  EXPECT_EQ(on.dim, kMeasuredAppearanceDim);
  EXPECT_EQ(on.n_images, 4);
  EXPECT_EQ(choose_appearance(*photos, -1, false).dim, 0);  // nerf: no such input
  EXPECT_EQ(choose_appearance(*photos, 0, true).dim, 0);
  EXPECT_EQ(choose_appearance(*rgba, 6, true).dim, 6);
  EXPECT_THROW(choose_appearance(*photos, 6, false), Error);
  EXPECT_THROW(choose_appearance(*photos, -2, true), Error);

  TrainerOptions o;
  o.appearance_embedding = -1;
  o.occupancy_resolution = 16;
  o.field_overrides = {{"grid", {{"log2_hashmap_size", 10}}}};
  TrainerOptions asked = o;
  asked.appearance_embedding = kMeasuredAppearanceDim;
  const Trainer t_photo(photos, asked), t_rgba(rgba, o), t_auto(photos, o);
  EXPECT_EQ(t_auto.options().appearance_embedding, 0);  // the decision is stored
  EXPECT_EQ(t_photo.options().appearance_embedding, kMeasuredAppearanceDim);
  EXPECT_EQ(t_photo.model().field().conditioning().n_images, 4);
  EXPECT_EQ(t_rgba.options().appearance_embedding, 0);
  EXPECT_FALSE(t_rgba.model().field().conditioning().uses_image());
  const ResolvedConfig rp = resolve_training_config(t_photo), rr = resolve_training_config(t_rgba);
  EXPECT_EQ(rp.json["appearance_embedding"]["dim"], kMeasuredAppearanceDim);
  EXPECT_EQ(rr.json["appearance_embedding"]["dim"], 0);
  auto has = [](const ResolvedConfig& r, const std::string& s) {
    for (const std::string& l : r.lines)
      if (l.find(s) != std::string::npos) return true;
    return false;
  };
  EXPECT_TRUE(has(rp, "appearance embedding: used")) << "the printed config says it is on";
  EXPECT_TRUE(has(rp, "(asked)")) << "and why";
  EXPECT_TRUE(has(resolve_training_config(t_auto), "appearance embedding: left out (auto: opaque photos"));
  EXPECT_TRUE(has(rr, "appearance embedding: left out")) << "the printed config says it is off";
  EXPECT_TRUE(has(rr, "alpha channel")) << "and why";
  TrainerOptions nerf = o;
  nerf.model = "nerf";
  nerf.field_overrides = nlohmann::json::object();
  EXPECT_EQ(Trainer(photos, nerf).options().appearance_embedding, 0);
}

// Mean colour of the rays of `view` that hit the scene, rendered by the model's field with every
// sample conditioned on `image` (-1: no image, the mean embedding).
double mean_render(const NerfModel& model, const View& v, int image) {
  const int n = v.width() * v.height();
  std::vector<Eigen::Vector3f> origins(static_cast<size_t>(n)), dirs(static_cast<size_t>(n));
  for (int p = 0; p < n; ++p) {
    const Ray r = pixel_center_ray(v.intrinsics, v.c2w, p % v.width(), p / v.width());
    origins[size_t(p)] = r.origin;
    dirs[size_t(p)] = r.direction;
  }
  const SampleBuffer m = model.march_rays(origins.data(), dirs.data(), nullptr, n, 0.0f, 1024);
  std::vector<float> pos, sdir;
  model.sample_inputs(m, origins.data(), dirs.data(), &pos, &sdir);
  const int64_t ns = m.n_samples();
  std::vector<float> sigma(static_cast<size_t>(ns)), rgb(size_t(ns) * 3), out(size_t(n) * 3), opacity(static_cast<size_t>(n));
  std::vector<int32_t> images(size_t(ns), image);
  SampleConditioning cond;
  cond.image = image >= 0 ? images.data() : nullptr;
  model.field().forward_encoded(nullptr, nullptr, pos.data(), sdir.data(), &cond, ns, model.params().data(),
                                sigma.data(), rgb.data(), false);
  CompositeOptions co;  // on black, as the dataset
  CompositeOutputs couts;
  couts.rgb = out.data();
  couts.opacity = opacity.data();
  composite_forward(m.view(), sigma.data(), rgb.data(), co, couts);
  double sum = 0;
  for (float c : out) sum += c;
  return sum / double(out.size());
}

// Two exposures of the same views: the bright and the dark copy of each pose get different
// embeddings, and the field's mean-embedding render lies between the two exposures' renders.
TEST(AppearanceEmbedding, TwoExposuresGetDifferentEmbeddingsAndTheMeanRendersBetween) {
  auto base = builtin(24, 6);
  auto data = std::make_shared<Dataset>(*base);
  data->background = Eigen::Vector3f::Zero();
  data->train.clear();
  for (const View& v : base->train) data->train.push_back(as_photo(v, 1.0f));   // images 0..5: bright
  for (const View& v : base->train) data->train.push_back(as_photo(v, 0.45f));  // images 6..11: dark
  data->test.clear();
  for (const View& v : base->test) data->test.push_back(as_photo(v, 1.0f));
  TrainerOptions o;
  o.appearance_embedding = 4;
  o.target_samples = 1 << 13;
  o.occupancy_resolution = 32;
  o.field_overrides = {
      {"grid", {{"log2_hashmap_size", 14}, {"n_levels", 8}, {"n_features_per_level", 2}, {"finest_resolution", 128}}}};
  o.seed = 2;
  Trainer t(data, o);
  for (int i = 0; i < 200; ++i) ASSERT_TRUE(std::isfinite(t.step().loss));
  const NerfModel& model = t.model();
  const int dim = 4, n_images = 12;
  const float* table = model.params().data() + model.field().n_params() - size_t(n_images * dim);
  // The embeddings: the two exposures' centroids lie further apart than the images of one
  // exposure lie from theirs (the poses differ within a group, so its images differ too).
  std::vector<double> centroid(2 * dim, 0.0);
  for (int k = 0; k < n_images; ++k)
    for (int c = 0; c < dim; ++c) centroid[size_t((k / 6) * dim + c)] += table[k * dim + c] / 6.0;
  auto norm = [&](auto f) {
    double d = 0;
    for (int c = 0; c < dim; ++c) d += f(c) * f(c);
    return std::sqrt(d);
  };
  const double apart = norm([&](int c) { return centroid[size_t(c)] - centroid[size_t(dim + c)]; });
  double spread = 0;
  for (int k = 0; k < n_images; ++k)
    spread += norm([&](int c) { return double(table[k * dim + c]) - centroid[size_t((k / 6) * dim + c)]; }) / n_images;
  EXPECT_GT(apart, spread) << "embeddings follow the exposure more than the pose";
  // Rendered with each image's embedding, every bright image's is brighter than every dark
  // image's; the mean embedding (what novel views get) renders between the two exposures.
  const View& v = data->test[0];
  double min_bright = 1e9, max_dark = -1e9, bright = 0, dark = 0;
  for (int k = 0; k < n_images; ++k) {
    const double r = mean_render(model, v, k);
    if (k < 6) {
      min_bright = std::min(min_bright, r);
      bright += r / 6;
    } else {
      max_dark = std::max(max_dark, r);
      dark += r / 6;
    }
  }
  const double mean = mean_render(model, v, -1);
  EXPECT_GT(min_bright, max_dark);
  EXPECT_LT(dark, 0.8 * bright) << "the dark images' embeddings render darker";
  EXPECT_GT(mean, dark);
  EXPECT_LT(mean, bright) << "the mean embedding renders between the exposures";
}

// Snapshots keep the table and the choice; resuming continues exactly; a snapshot from before
// the embedding (no "appearance_embedding" anywhere in its config) still loads and renders the same.
TEST(AppearanceEmbedding, SnapshotRoundTripAndOldSnapshotsLoad) {
  auto base = builtin(16, 4);
  auto photos = std::make_shared<Dataset>(*base);
  for (View& v : photos->train) v = as_photo(v, 1.0f);
  TrainerOptions o;
  o.appearance_embedding = 3;
  o.target_samples = 1 << 12;
  o.occupancy_resolution = 16;
  o.field_overrides = {{"grid", {{"log2_hashmap_size", 10}}}};
  Trainer t(photos, o);
  for (int i = 0; i < 12; ++i) t.step();
  const std::vector<uint8_t> bytes = serialize_snapshot(t.snapshot());
  const Snapshot back = parse_snapshot(bytes.data(), bytes.size(), "mem");
  EXPECT_EQ(back.config["field"]["appearance_embedding"]["dim"], 3);
  EXPECT_EQ(back.config["trainer"]["appearance_embedding"], 3);
  std::unique_ptr<NerfModel> m = model_from_snapshot(back);
  EXPECT_EQ(m->params(), t.model().params());
  EXPECT_EQ(m->field().conditioning().n_images, 4);
  const View& v = photos->test[0];
  EXPECT_EQ(m->render(v.intrinsics, v.c2w).rgb.data, t.model().render(v.intrinsics, v.c2w).rgb.data);
  Trainer resumed(photos, back);
  EXPECT_EQ(resumed.appearance_choice().dim, 3);
  t.step();
  resumed.step();
  EXPECT_EQ(t.model().params(), resumed.model().params());
  // Resuming on a dataset with another number of training images is refused.
  auto fewer = std::make_shared<Dataset>(*photos);
  fewer->train.pop_back();
  EXPECT_THROW(Trainer(fewer, back), Error);

  // An old snapshot: trained without the embedding, its config has no key for it.
  TrainerOptions off = o;
  off.appearance_embedding = 0;
  Trainer t_off(photos, off);
  for (int i = 0; i < 5; ++i) t_off.step();
  Snapshot old = t_off.snapshot();
  old.config["field"].erase("appearance_embedding");
  old.config["trainer"].erase("appearance_embedding");
  const std::vector<uint8_t> old_bytes = serialize_snapshot(old);
  const Snapshot old_back = parse_snapshot(old_bytes.data(), old_bytes.size(), "old");
  std::unique_ptr<NerfModel> mo = model_from_snapshot(old_back);
  EXPECT_FALSE(mo->field().conditioning().uses_image());
  EXPECT_EQ(mo->render(v.intrinsics, v.c2w).rgb.data, t_off.model().render(v.intrinsics, v.c2w).rgb.data);
  Trainer resumed_old(photos, old_back);
  EXPECT_EQ(resumed_old.options().appearance_embedding, 0);
  EXPECT_EQ(resumed_old.appearance_choice().dim, 0);
}

}  // namespace
}  // namespace pleno
