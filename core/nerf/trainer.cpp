#include "core/nerf/trainer.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <random>

#include "core/data/dataset_io.h"
#include "core/util/error.h"
#include "core/util/log.h"
#include "core/image/metrics.h"
#include "core/camera/rays.h"
#include "core/render/sampler.h"
#include "core/util/random.h"
#include "core/util/thread_pool.h"
#include "core/render/volume_renderer.h"

namespace pleno {

nlohmann::json TrainerOptions::to_json() const {
  return {{"model", model},
          {"scene", scene},
          {"field_overrides", field_overrides},
          {"appearance_embedding", appearance_embedding},
          {"target_samples", target_samples},
          {"max_rays", max_rays},
          {"hierarchical_max_rays", hierarchical_max_rays},
          {"max_samples_per_ray", max_samples_per_ray},
          {"march_steps", march_steps},
          {"occupancy_resolution", occupancy_resolution},
          {"occupancy_every", occupancy_every},
          {"occupancy_every_late", occupancy_every_late},
          {"occupancy_warmup", occupancy_warmup},
          {"occupancy_fraction", occupancy_fraction},
          {"occupancy_decay", occupancy_decay},
          {"occupancy_threshold", occupancy_threshold},
          {"occupancy_threshold_early", occupancy_threshold_early},
          {"occupancy_early_steps", occupancy_early_steps},
          {"occupancy_from_samples", occupancy_from_samples},
          {"compact", compact},
          {"lr", lr},
          {"beta1", beta1},
          {"beta2", beta2},
          {"eps", eps},
          {"weight_decay", weight_decay},
          {"loss", pleno::to_json(loss)},
          {"budget_steps", budget_steps},
          {"budget_seconds", budget_seconds},
          {"lr_warmup_steps", lr_warmup_steps},
          {"lr_decay_start", lr_decay_start},
          {"lr_final_factor", lr_final_factor},
          {"lr_decay_min_step", lr_decay_min_step},
          {"random_background", random_background},
          {"pixel_jitter", pixel_jitter},
          {"pixel_rays", pixel_rays},
          {"pixel_rays_epochs", pixel_rays_epochs},
          {"error_map_resolution", error_map_resolution},
          {"error_map_uniform", error_map_uniform},
          {"transmittance_stop", transmittance_stop},
          {"ema_decay", ema_decay},
          {"seed", seed}};
}

TrainerOptions TrainerOptions::from_json(const nlohmann::json& j) {
  // Keys a snapshot from before a key existed lacks keep today's default: those runs trained
  // without that feature (a constant learning rate, every marched sample trained) and resume
  // with it.
  TrainerOptions o;
  o.model = j.value("model", o.model);
  o.scene = j.value("scene", o.scene);
  o.field_overrides = j.value("field_overrides", o.field_overrides);
  // A snapshot from before the embedding trained without it (its field config says so too).
  o.appearance_embedding = j.value("appearance_embedding", 0);
  o.target_samples = j.value("target_samples", o.target_samples);
  o.max_rays = j.value("max_rays", o.max_rays);
  o.hierarchical_max_rays = j.value("hierarchical_max_rays", o.hierarchical_max_rays);
  o.max_samples_per_ray = j.value("max_samples_per_ray", o.max_samples_per_ray);
  // Unlike the keys above, a snapshot without it keeps what it was trained with: its densities
  // are calibrated to that step.
  o.march_steps = j.value("march_steps", NerfModel::kInstantNgpMarchSteps);
  if (o.march_steps < 16 || o.march_steps > 16384)
    throw Error(error_text("", "trainer.march_steps", "expected an integer in [16, 16384], got " +
                                                          std::to_string(o.march_steps)));
  o.occupancy_resolution = j.value("occupancy_resolution", o.occupancy_resolution);
  o.occupancy_every = j.value("occupancy_every", o.occupancy_every);
  o.occupancy_every_late = j.value("occupancy_every_late", o.occupancy_every);
  for (const auto& [key, v] : {std::pair<const char*, int>{"occupancy_every", o.occupancy_every},
                               {"occupancy_every_late", o.occupancy_every_late}})
    if (v < 1)
      throw Error(error_text("", std::string("trainer.") + key, "expected a positive integer, got " + std::to_string(v)));
  o.occupancy_warmup = j.value("occupancy_warmup", o.occupancy_warmup);
  o.occupancy_fraction = j.value("occupancy_fraction", o.occupancy_fraction);
  o.occupancy_decay = j.value("occupancy_decay", o.occupancy_decay);
  // Snapshots from before the option: instant-ngp's 1%, what they were trained with.
  o.occupancy_threshold = j.value("occupancy_threshold", OccupancyGrid::kMaxThreshold);
  o.occupancy_threshold_early = j.value("occupancy_threshold_early", OccupancyGrid::kMaxThreshold);
  o.occupancy_early_steps = j.value("occupancy_early_steps", int64_t(0));
  for (const auto& [key, v] : {std::pair<const char*, float>{"occupancy_threshold", o.occupancy_threshold},
                               {"occupancy_threshold_early", o.occupancy_threshold_early}})
    if (!OccupancyGrid::valid_threshold_cap(v))
      throw Error(
          error_text("", std::string("trainer.") + key, "expected a number in (0, 1], got " + std::to_string(v)));
  if (o.occupancy_early_steps < 0)
    throw Error(error_text("", "trainer.occupancy_early_steps",
                           "expected a non-negative integer, got " + std::to_string(o.occupancy_early_steps)));
  o.occupancy_from_samples = j.value("occupancy_from_samples", o.occupancy_from_samples);
  o.compact = j.value("compact", o.compact);
  // Snapshots from before the per-model default stored the learning rate they trained with.
  o.lr = j.value("lr", o.lr);
  o.beta1 = j.value("beta1", o.beta1);
  o.beta2 = j.value("beta2", o.beta2);
  o.eps = j.value("eps", o.eps);
  o.weight_decay = j.value("weight_decay", o.weight_decay);
  if (j.contains("loss")) o.loss = loss_config_from_json(j["loss"]);
  o.budget_steps = j.value("budget_steps", o.budget_steps);
  o.budget_seconds = j.value("budget_seconds", o.budget_seconds);
  o.lr_warmup_steps = j.value("lr_warmup_steps", o.lr_warmup_steps);
  o.lr_decay_start = j.value("lr_decay_start", o.lr_decay_start);
  o.lr_final_factor = j.value("lr_final_factor", o.lr_final_factor);
  o.lr_decay_min_step = j.value("lr_decay_min_step", o.lr_decay_min_step);
  o.random_background = j.value("random_background", o.random_background);
  o.pixel_jitter = j.value("pixel_jitter", 1.0f);
  if (!(o.pixel_jitter >= 0.0f && o.pixel_jitter <= 1.0f))
    throw Error(error_text("", "trainer.pixel_jitter", "expected a number in [0, 1], got " +
                                                           std::to_string(o.pixel_jitter)));
  // Snapshots from before the option trained one ray a pixel.
  o.pixel_rays = j.value("pixel_rays", 1);
  if (o.pixel_rays != 0 && pixel_rays_side(o.pixel_rays) == 0)
    throw Error(error_text("", "trainer.pixel_rays", "expected 0 (auto), 1, 4, 9 or 16 rays a pixel, got " +
                                                         std::to_string(o.pixel_rays)));
  o.pixel_rays_epochs = j.value("pixel_rays_epochs", o.pixel_rays_epochs);
  if (!(o.pixel_rays_epochs >= 0 && std::isfinite(o.pixel_rays_epochs)))
    throw Error(error_text("", "trainer.pixel_rays_epochs", "expected a finite number >= 0, got " +
                                                                std::to_string(o.pixel_rays_epochs)));
  o.error_map_resolution = j.value("error_map_resolution", o.error_map_resolution);
  o.error_map_uniform = j.value("error_map_uniform", o.error_map_uniform);
  o.transmittance_stop = j.value("transmittance_stop", o.transmittance_stop);
  o.ema_decay = j.value("ema_decay", o.ema_decay);
  o.seed = j.value("seed", o.seed);
  return o;
}

double TrainerOptions::lr_factor(int64_t step, double progress) const {
  double f = 1.0;
  if (lr_warmup_steps > 0 && step < lr_warmup_steps) f = 0.01 + 0.99 * double(step) / double(lr_warmup_steps);
  const double start = std::clamp(double(lr_decay_start), 0.0, 1.0);
  if (progress > start && start < 1.0 && step >= lr_decay_min_step) {
    const double x = std::min(1.0, (progress - start) / (1.0 - start));
    f *= std::pow(double(lr_final_factor), x);
  }
  return f;
}

namespace {

nlohmann::json field_config_for(const TrainerOptions& o) {
  nlohmann::json cfg = default_field_config(o.model);
  cfg.merge_patch(o.field_overrides);
  return cfg;
}

AdamConfig adam_options(const TrainerOptions& o) {
  AdamConfig a;
  a.lr = o.lr;
  a.beta1 = o.beta1;
  a.beta2 = o.beta2;
  a.eps = o.eps;
  a.weight_decay = o.weight_decay;
  return a;
}

// The optimiser state as the snapshot's float section: [4 header words][m][v][sparse entry
// steps]; integers are stored bit for bit (memcpy), not converted.
std::vector<float> pack_adam_state(const Adam& adam) {
  std::vector<float> out;
  auto put_u32 = [&](uint32_t v) {
    float f;
    std::memcpy(&f, &v, 4);
    out.push_back(f);
  };
  put_u32(uint32_t(adam.steps()));
  put_u32(uint32_t(adam.steps() >> 32));
  put_u32(uint32_t(adam.skipped_steps()));
  put_u32(uint32_t(adam.skipped_steps() >> 32));
  out.insert(out.end(), adam.first_moment().begin(), adam.first_moment().end());
  out.insert(out.end(), adam.second_moment().begin(), adam.second_moment().end());
  for (uint32_t e : adam.sparse_row_steps()) put_u32(e);
  return out;
}

void unpack_adam_state(const std::vector<float>& in, Adam* adam) {
  // The counters: one a sparse row, or (snapshots written before row counters) one a sparse entry.
  const size_t n = adam->n_params(), rows = adam->sparse_row_steps().size(), entries = adam->sparse_entry_count();
  if (in.size() != 4 + 2 * n + rows && in.size() != 4 + 2 * n + entries)
    throw Error(error_text("snapshot", "optimizer_state", "size " + std::to_string(in.size()) + " does not match the model (expected " +
                                                               std::to_string(4 + 2 * n + rows) + ")"));
  const size_t ne = in.size() - 4 - 2 * n;
  auto get_u32 = [&](size_t i) {
    uint32_t v;
    std::memcpy(&v, &in[i], 4);
    return v;
  };
  const int64_t steps = int64_t(get_u32(0)) | (int64_t(get_u32(1)) << 32);
  const int64_t skipped = int64_t(get_u32(2)) | (int64_t(get_u32(3)) << 32);
  std::vector<float> m(in.begin() + 4, in.begin() + 4 + long(n)), v(in.begin() + 4 + long(n), in.begin() + 4 + 2 * long(n));
  std::vector<uint32_t> e(ne);
  for (size_t i = 0; i < ne; ++i) e[i] = get_u32(4 + 2 * n + i);
  adam->set_state(steps, skipped, std::move(m), std::move(v), std::move(e));
}

}  // namespace

TrainingRays sample_training_rays(const Dataset& data, const TrainerOptions& options, int n, uint64_t step_seed,
                                  const ErrorMap& error_map, int rays_per_pixel) {
  TrainingRays t;
  t.origins.resize(size_t(n));
  t.dirs.resize(size_t(n));
  t.target.resize(size_t(n));
  t.background.resize(size_t(n));
  t.jitter.resize(size_t(n));
  t.image.resize(size_t(n));
  const bool by_error = !error_map.empty();
  if (by_error) t.cell.resize(size_t(n));
  // Pixel g's rays are rays [g * k, (g + 1) * k): one pick, target and background, each ray in its
  // own cell of the pixel's side x side grid.
  const int k = rays_per_pixel, side = pixel_rays_side(k);
  if (side == 0 || n % k != 0)
    throw Error(error_text("", "trainer.pixel_rays", strprintf("expected 1, 4, 9 or 16 dividing the %d rays, got %d", n, k)));
  // A single ray within pixel_jitter of the pixel's centre; several tile the whole pixel.
  const float spread = k == 1 ? options.pixel_jitter : 1.0f;
  ThreadPool::global().parallel_for(
      n / k,
      [&](int64_t b, int64_t e, int) {
        // In groups of kGroup pixels: first every pixel's pick, whose value is prefetched (a
        // random pixel of a random view is a cache miss), then the rays themselves.
        constexpr int64_t kGroup = 16;
        struct Pick {
          SplitMix64 rng;
          int vi, x, y;
        };
        Pick picks[kGroup];
        for (int64_t g = b; g < e; g += kGroup) {
          const int64_t g_end = std::min(e, g + kGroup);
          for (int64_t r = g; r < g_end; ++r) {
            // splitmix64 rather than a per-ray std::mt19937_64: seeding a Mersenne twister fills
            // 312 words, which cost 4% of a training run for the dozen numbers a ray draws.
            SplitMix64 rng{mix_seeds(step_seed, uint64_t(r))};
            int vi = int(rng.next() % data.train.size());
            const View* view = &data.train[size_t(vi)];
            int x = int(rng.next() % uint64_t(view->width())), y = int(rng.next() % uint64_t(view->height()));
            if (by_error && rng.uniform_float() >= options.error_map_uniform) {
              const int64_t c = error_map.pick(double(rng.next() >> 11) * (1.0 / 9007199254740992.0));
              vi = error_map.view_of(c);
              view = &data.train[size_t(vi)];
              int x0, x1, y0, y1;
              error_map.pixels(c, view->width(), view->height(), &x0, &x1, &y0, &y1);
              x = x0 + int(rng.next() % uint64_t(x1 - x0));
              y = y0 + int(rng.next() % uint64_t(y1 - y0));
            }
            __builtin_prefetch(view->pixel_address(x, y));
            picks[r - g] = {rng, vi, x, y};
          }
          for (int64_t pg = g; pg < g_end; ++pg) {
            Pick& pick = picks[pg - g];
            SplitMix64& rng = pick.rng;
            auto u = [&rng] { return rng.uniform_float(); };
            const int vi = pick.vi, x = pick.x, y = pick.y;
            const View& v = data.train[size_t(vi)];
            const float alpha = v.channels() == 4 ? v.value(x, y, 3) : 1.0f;
            const int32_t cell = by_error ? error_map.cell_of(vi, x, y, v.width(), v.height()) : 0;
            Eigen::Vector3f bg = data.background;
            for (int j = 0; j < k; ++j) {
              const int64_t r = pg * k + j;
              t.image[size_t(r)] = int32_t(vi);
              if (by_error) t.cell[size_t(r)] = cell;
              // (Draws in statement order: the order of a call's arguments is unspecified.)
              const float ux = u(), uy = u();
              const float cx = (float(j % side) + ux) / float(side), cy = (float(j / side) + uy) / float(side);
              const float jx = 0.5f + spread * (cx - 0.5f), jy = 0.5f + spread * (cy - 0.5f);
              const Ray ray = pixel_ray(v.intrinsics, v.c2w, x + jx, y + jy);
              t.origins[r] = ray.origin;
              t.dirs[r] = ray.direction;
              if (j == 0 && options.random_background && v.channels() == 4)
                for (int c = 0; c < 3; ++c) bg[c] = u();
              for (int c = 0; c < 3; ++c) t.target[r][c] = v.value(x, y, c) * alpha + bg[c] * (1.0f - alpha);
              t.background[r] = bg;
              t.jitter[r] = u();
            }
          }
        }
      },
      64);
  return t;
}

PixelLoss pixel_mean_loss(const LossConfig& cfg, const float* ray_rgb, const float* ray_target, int64_t n_rays, int k,
                          float* pixel_rgb, float* d_ray_rgb) {
  const int64_t np = n_rays / k;
  std::vector<float> pixel_target;
  const float* target = ray_target;
  if (k == 1) {
    std::copy(ray_rgb, ray_rgb + n_rays * 3, pixel_rgb);
  } else {
    pixel_target.resize(size_t(np) * 3);
    for (int64_t p = 0; p < np; ++p)
      for (int c = 0; c < 3; ++c) {
        float sum = 0;
        for (int j = 0; j < k; ++j) sum += ray_rgb[(p * k + j) * 3 + c];
        pixel_rgb[p * 3 + c] = sum / float(k);
        pixel_target[size_t(p) * 3 + c] = ray_target[p * k * 3 + c];
      }
    target = pixel_target.data();
  }
  PixelLoss out;
  out.loss = compute_loss(cfg, pixel_rgb, target, np * 3, d_ray_rgb);
  out.sq_err = mse(pixel_rgb, target, np * 3) * double(np * 3);
  // d(mean)/d(ray) = 1 / k into every ray of the pixel, from the last ray back (in place: ray r
  // reads pixel r / k, which no later ray has overwritten).
  if (k > 1)
    for (int64_t r = n_rays - 1; r >= 0; --r)
      for (int c = 0; c < 3; ++c) d_ray_rgb[r * 3 + c] = d_ray_rgb[(r / k) * 3 + c] / float(k);
  return out;
}

// nerf: the paper's 5e-4 is tuned for 300k steps of 4096 rays; within minutes on two cores (tens
// to hundreds of steps of 256 rays) 2e-3 learns faster (lego_half, 40 steps: 15.7 dB training
// PSNR against 13.0 at 5e-4), and 1e-2 collapses (5.5 dB).
float default_learning_rate(const std::string& model) { return model == "nerf" ? 2e-3f : 1e-2f; }

Trainer::Trainer(std::shared_ptr<const Dataset> dataset, const TrainerOptions& options)
    : m_dataset(std::move(dataset)), m_options(options) {
  if (!m_dataset || m_dataset->train.empty()) throw Error("trainer: the dataset has no training views");
  if (!(m_options.lr > 0)) m_options.lr = default_learning_rate(m_options.model);
  nlohmann::json field_config = field_config_for(m_options);
  {
    const std::unique_ptr<Field> probe = make_field(field_config);
    m_scene = choose_scene(*m_dataset, m_options.scene, !probe->sampling().hierarchical());
    m_appearance = choose_appearance(*m_dataset, m_options.appearance_embedding,
                                     probe->config().contains("appearance_embedding"));
  }
  m_options.appearance_embedding = m_appearance.dim;
  if (m_appearance.dim > 0)
    field_config["appearance_embedding"] = {{"dim", m_appearance.dim}, {"n_images", m_appearance.n_images}};
  // One occupancy cascade per doubling of the box over the scene's content (instant-ngp);
  // contracted space is one cube.
  const int cascades = m_scene.space.contracted()
                           ? 1
                           : std::clamp(1 + int(std::ceil(std::log2(std::max(1.0, m_dataset->aabb_scale)) - 1e-9)), 1, 8);
  m_model = std::make_unique<NerfModel>(field_config, m_dataset->aabb, m_options.occupancy_resolution,
                                        cascades, m_scene.space, m_options.march_steps);
  m_model->grid().set_threshold_cap(m_options.occupancy_threshold_at(0));
  if (m_options.pixel_rays == 0) m_options.pixel_rays = m_model->hierarchical() ? 1 : 4;
  m_model->init_params(m_options.seed + 1);
  init();
}

Trainer::Trainer(std::shared_ptr<const Dataset> dataset, const Snapshot& snap) : m_dataset(std::move(dataset)) {
  if (!m_dataset || m_dataset->train.empty()) throw Error("trainer: the dataset has no training views");
  m_options = TrainerOptions::from_json(snap.config.value("trainer", nlohmann::json::object()));
  if (m_options.pixel_rays == 0) m_options.pixel_rays = 1;  // saved unresolved: never by a Trainer
  if (!(m_options.lr > 0)) m_options.lr = default_learning_rate(m_options.model);
  m_model = model_from_snapshot(snap);
  m_scene.requested = m_options.scene;
  m_scene.space = m_model->space();
  m_scene.reason = "from the snapshot";
  const FieldConditioning fc = m_model->field().conditioning();
  m_appearance.requested = m_options.appearance_embedding;
  m_appearance.dim = fc.appearance_dim;
  m_appearance.n_images = fc.n_images;
  m_appearance.reason = "from the snapshot";
  if (fc.uses_image() && fc.n_images != int(m_dataset->train.size()))
    throw Error(error_text("snapshot", "appearance_embedding",
                           "trained with one embedding per image of " + std::to_string(fc.n_images) +
                               " training views, but the dataset has " + std::to_string(m_dataset->train.size())));
  m_step = snap.config.value("step", int64_t(0));
  m_seconds = snap.config.value("train_seconds", 0.0);
  m_samples_per_ray = snap.config.value("samples_per_ray", 16.0);
  m_pixels_trained = snap.config.value("pixels_trained", int64_t(0));
  init();
  if (!snap.optimizer_state.empty()) unpack_adam_state(snap.optimizer_state, m_adam.get());
}

void Trainer::init() {
  if (m_options.pixel_rays != 1 && m_model->hierarchical())
    throw Error(error_text("", "trainer.pixel_rays", "expected 1 for the nerf model (several rays a pixel need a grid model, ngp)"));
  m_train_pixels = 0;
  for (const View& v : m_dataset->train) m_train_pixels += int64_t(v.width()) * v.height();
  m_model->set_render_pixel_rays(pixel_rays_now());
  m_adam = std::make_unique<Adam>(m_model->params().size(), m_model->param_groups(), adam_options(m_options));
  m_grads.assign(m_model->params().size(), 0.0f);
  m_grads_dirty = false;
}

const NerfModel& Trainer::eval_model() const {
  if (!(m_options.ema_decay > 0) || m_ema_steps == 0) return *m_model;
  if (!m_ema_model) m_ema_model = std::make_unique<NerfModel>(*m_model);
  m_ema_model->grid() = m_model->grid();
  std::vector<float>& p = m_ema_model->params();
  const double debias = 1.0 / (1.0 - std::pow(double(m_options.ema_decay), double(m_ema_steps)));
  for (size_t i = 0; i < p.size(); ++i) p[i] = float(double(m_ema[i]) * debias);
  return *m_ema_model;
}

Snapshot Trainer::snapshot() const {
  Snapshot s;
  s.config = {{"field", m_model->field().config()},
              {"trainer", m_options.to_json()},
              {"aabb", {m_model->aabb().min().x(), m_model->aabb().min().y(), m_model->aabb().min().z(),
                        m_model->aabb().max().x(), m_model->aabb().max().y(), m_model->aabb().max().z()}},
              {"scene", m_model->space().to_json()},
              {"step", m_step},
              {"train_seconds", m_seconds},
              {"samples_per_ray", m_samples_per_ray},
              {"pixels_trained", m_pixels_trained},
              {"render_pixel_rays", m_model->render_pixel_rays()}};
  record_dataset(*m_dataset, &s.config);
  s.params = m_model->params();
  s.optimizer_state = pack_adam_state(*m_adam);
  s.occupancy_resolution = m_model->grid().resolution();
  s.occupancy_cascades = m_model->grid().cascades();
  s.occupancy_updates = m_model->grid().updates();
  s.occupancy = m_model->grid().values();
  return s;
}

std::unique_ptr<NerfModel> model_from_snapshot(const Snapshot& snap) {
  const nlohmann::json& c = snap.config;
  if (!c.contains("field") || !c.contains("aabb") || !c["aabb"].is_array() || c["aabb"].size() != 6)
    throw Error(error_text("snapshot", "config", "missing \"field\" or a 6-number \"aabb\""));
  Eigen::AlignedBox3d box(Eigen::Vector3d(c["aabb"][0], c["aabb"][1], c["aabb"][2]),
                          Eigen::Vector3d(c["aabb"][3], c["aabb"][4], c["aabb"][5]));
  const TrainerOptions trained_with = TrainerOptions::from_json(c.value("trainer", nlohmann::json::object()));
  // Snapshots from before scene contraction have no "scene": the box.
  auto model = std::make_unique<NerfModel>(c["field"], box, std::max(1, snap.occupancy_resolution),
                                           snap.occupancy_resolution > 0 ? snap.occupancy_cascades : 1,
                                           SceneSpace::from_json(c.value("scene", nlohmann::json())),
                                           trained_with.march_steps);
  // What it rendered with when saved (snapshots from before the option: one ray a pixel).
  model->set_render_pixel_rays(c.value("render_pixel_rays", 1));
  if (snap.params.size() != model->params().size())
    throw Error(error_text("snapshot", "params",
                           "holds " + std::to_string(snap.params.size()) + " parameters but its field config needs " +
                               std::to_string(model->params().size())));
  model->params() = snap.params;
  model->grid().set_threshold_cap(trained_with.occupancy_threshold_at(c.value("step", int64_t(0))));
  if (snap.occupancy_resolution > 0) model->grid().set_state(snap.occupancy, snap.occupancy_updates);
  return model;
}

double Trainer::progress() const {
  double p = 0;
  if (m_options.budget_steps > 0) p = std::max(p, double(m_step) / double(m_options.budget_steps));
  if (m_options.budget_seconds > 0) p = std::max(p, m_seconds / m_options.budget_seconds);
  return std::min(p, 1.0);
}

int Trainer::pixel_rays_now() const {
  if (m_options.pixel_rays == 1) return 1;
  return double(m_pixels_trained) >= m_options.pixel_rays_epochs * double(m_train_pixels) ? m_options.pixel_rays : 1;
}

double Trainer::learning_rate() const { return double(m_options.lr) * m_options.lr_factor(m_step, progress()); }

void Trainer::train_chunk(const PackedSamples& s, const float* pos, const float* dir,
                          const SampleConditioning& ray_cond, const float* encoding,
                          const int64_t* encoding_rows, const float* params, float* d_params, const float* target, const float* background, int64_t n_batch, double* loss,
                          double* sq_err, float* weights_out) {
  const Field& field = m_model->field();
  const int64_t nr = s.n_rays, ns = s.n_samples();
  m_sigma.resize(size_t(ns));
  m_rgb.resize(size_t(ns) * 3);
  m_d_sigma.resize(size_t(ns));
  m_d_rgb.resize(size_t(ns) * 3);
  m_pred.resize(size_t(nr) * 3);
  m_d_pred.resize(size_t(nr) * 3);
  std::unique_ptr<FieldContext> ctx;
  if (ns > 0) {
    const SampleConditioning cond = m_conditioning.expand(ray_cond, s.offsets, nr);
    ctx = field.forward_encoded(encoding, encoding_rows, pos, dir, &cond, ns, params, m_sigma.data(), m_rgb.data(),
                                true);
  }
  CompositeOptions copts;
  copts.t_stop = m_options.transmittance_stop;
  copts.background_per_ray = background;
  CompositeOutputs couts;
  couts.rgb = m_pred.data();
  couts.weights = weights_out;
  couts.tape = &m_tape;
  composite_forward(s, m_sigma.data(), m_rgb.data(), copts, couts);
  // The loss is the mean over the batch's pixels and channels: this chunk's mean, weighted by its share.
  const double share = double(nr) / double(n_batch);
  m_pixel_pred.resize(size_t(nr / m_step_pixel_rays) * 3);
  const PixelLoss l = pixel_mean_loss(m_options.loss, m_pred.data(), target, nr, m_step_pixel_rays,
                                      m_pixel_pred.data(), m_d_pred.data());
  *loss += share * l.loss;
  *sq_err += l.sq_err;
  for (float& g : m_d_pred) g = float(g * share);
  if (ns > 0) {
    composite_backward(s, m_sigma.data(), m_rgb.data(), copts, m_d_pred.data(), nullptr, nullptr, m_d_sigma.data(),
                       m_d_rgb.data(), &m_tape);
    field.backward(ctx.get(), pos, dir, ns, params, m_d_sigma.data(), m_d_rgb.data(), d_params);
  }
}

void Trainer::clear_stale_gradient() {
  // The optimiser's update leaves m_grads zero; a step without one (no samples, a non-finite
  // loss) or one that threw before it left its partial sums behind.
  if (m_grads_dirty) std::fill(m_grads.begin(), m_grads.end(), 0.0f);
  m_grads_dirty = true;
}

void Trainer::finish_step(StepStats* stats, bool has_samples, double loss, double sq_err, int64_t n_rays,
                          std::chrono::steady_clock::time_point t_start) {
  const double mse_batch = sq_err / (3.0 * double(std::max<int64_t>(1, n_rays / m_step_pixel_rays)));
  stats->rays = n_rays;
  stats->loss = mse_batch;
  stats->psnr = psnr_from_mse(mse_batch);
  stats->lr = learning_rate();
  // One optimiser step, skipped when the loss or any gradient is non-finite (Adam refuses
  // those) or when no ray reached the scene.
  AdamConfig a = m_adam->config();
  a.lr = float(stats->lr);
  m_adam->set_config(a);
  bool applied = false;
  const auto t_opt = std::chrono::steady_clock::now();
  // The update clears the gradient for the next step's accumulation (also when it refuses it);
  // without one, the next step's clear_stale_gradient() does.
  if (has_samples && std::isfinite(loss) && std::isfinite(sq_err)) {
    applied = m_adam->step_and_clear(m_model->params().data(), m_grads.data());
    m_grads_dirty = false;
  }
  stats->seconds_optimizer = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_opt).count();
  if (!applied) {
    ++m_skipped;
    stats->skipped = true;
  } else if (m_options.ema_decay > 0) {
    const std::vector<float>& p = m_model->params();
    if (m_ema.size() != p.size()) m_ema.assign(p.size(), 0.0f);
    const float d = m_options.ema_decay;
    float* ema = m_ema.data();
    ThreadPool::global().parallel_for(int64_t(p.size()), [&](int64_t b, int64_t e, int) {
      for (int64_t i = b; i < e; ++i) ema[i] = d * ema[i] + (1.0f - d) * p[size_t(i)];
    }, 1 << 14);
    ++m_ema_steps;
  }
  ++m_step;
  stats->step = m_step;
  stats->seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
  m_seconds += stats->seconds;
}

namespace {

std::vector<float> flatten(const std::vector<Eigen::Vector3f>& v, size_t first, size_t n) {
  std::vector<float> out(n * 3);
  for (size_t k = 0; k < n; ++k)
    for (int c = 0; c < 3; ++c) out[k * 3 + c] = v[first + k][c];
  return out;
}

}  // namespace

StepStats Trainer::step() {
  if (m_model->hierarchical()) return step_hierarchical();
  const auto t_start = std::chrono::steady_clock::now();
  StepStats stats;
  NerfModel& model = *m_model;
  const Dataset& data = *m_dataset;
  const int max_s = m_options.max_samples_per_ray;
  // Whole pixels of pixel_rays_now() rays each.
  const int per_pixel = m_step_pixel_rays = pixel_rays_now();
  int n_rays_marched = int(std::clamp<double>(
      double(m_options.target_samples) / std::max(1.0, m_samples_per_ray), 64.0, double(m_options.max_rays)));
  n_rays_marched = std::max(per_pixel, n_rays_marched - n_rays_marched % per_pixel);
  const uint64_t step_seed = mix_seeds(m_options.seed, uint64_t(m_step));

  // 1. Rays: random pixels of random training views, jittered around the pixel centre; targets.
  if (m_options.error_map_resolution > 0) {
    if (m_error_map.empty()) m_error_map = ErrorMap(int(data.train.size()), m_options.error_map_resolution);
    m_error_map.rebuild();
  }
  const TrainingRays rays = sample_training_rays(data, m_options, n_rays_marched, step_seed, m_error_map, per_pixel);
  // 2. March. With compaction, in rounds with a density-only pass that stops each ray where it
  //    becomes opaque: only the samples before that point are kept (and trained), and the
  //    densities feed the occupancy grid; rays known to fall past the sample budget (step 3)
  //    stop early. Without, every marched sample is trained.
  SampleBuffer marched;
  std::vector<float> pos, sdir;
  if (m_options.compact) {
    marched = model.march_to_opacity(rays.origins.data(), rays.dirs.data(), rays.jitter.data(), n_rays_marched,
                                     float(data.near), max_s, m_options.transmittance_stop, m_options.target_samples,
                                     &pos, &sdir, &m_encoding, &m_encoding_rows, &stats.marched,
                                     m_options.occupancy_from_samples);
  } else {
    marched = model.march_rays(rays.origins.data(), rays.dirs.data(), rays.jitter.data(), n_rays_marched,
                               float(data.near), max_s);
    model.sample_inputs(marched, rays.origins.data(), rays.dirs.data(), &pos, &sdir);
    stats.marched = marched.n_samples();
  }

  const auto t_marched = std::chrono::steady_clock::now();
  stats.seconds_march = std::chrono::duration<double>(t_marched - t_start).count();

  // 3. Keep only as many rays as fit the sample budget (the running estimate of samples per ray
  //    is off while the grid changes; early on every cell is occupied).
  int n_rays =
      int(rays_within_budget(n_rays_marched, m_options.target_samples, [&](int64_t r) { return marched.count(r); }));
  n_rays = std::max(per_pixel, n_rays - n_rays % per_pixel);
  marched.truncate(n_rays);
  const std::vector<int64_t>& offsets = marched.offsets;
  const int64_t ns = marched.n_samples();
  stats.samples = ns;

  // 4. In chunks of whole rays (about kChunkSamples samples each, which bounds the memory of the
  //    forward contexts and keeps them in cache): the chunks' sum is the whole batch's gradient.
  constexpr int64_t kChunkSamples = int64_t(1) << 16;
  clear_stale_gradient();
  double loss = 0, sq_err = 0;
  std::vector<int64_t> chunk_offsets;
  for (int r0 = 0; r0 < n_rays;) {
    int r1 = r0 + per_pixel;
    while (r1 < n_rays && offsets[size_t(r1 + per_pixel)] - offsets[size_t(r0)] <= kChunkSamples) r1 += per_pixel;
    const int nr = r1 - r0;
    const int64_t s0 = offsets[size_t(r0)];
    chunk_offsets.resize(size_t(nr) + 1);
    for (int k = 0; k <= nr; ++k) chunk_offsets[size_t(k)] = offsets[size_t(r0 + k)] - s0;
    const PackedSamples packed{nr, chunk_offsets.data(), marched.t0.data() + s0, marched.t1.data() + s0};
    const std::vector<float> target = flatten(rays.target, size_t(r0), size_t(nr));
    const std::vector<float> bg = flatten(rays.background, size_t(r0), size_t(nr));
    const bool reuse = m_options.compact && model.field().encoding_width() > 0;
    SampleConditioning ray_cond;
    if (model.field().conditioning().uses_image()) ray_cond.image = rays.image.data() + r0;
    train_chunk(packed, pos.data() + s0 * 3, sdir.data() + s0 * 3, ray_cond, reuse ? m_encoding.data() : nullptr,
                reuse ? m_encoding_rows.data() + s0 : nullptr, model.params().data(), m_grads.data(),
                target.data(), bg.data(), n_rays, &loss, &sq_err, nullptr);
    if (!rays.cell.empty()) {
      // The error map follows each trained pixel's squared error (mean over the channels), in ray order.
      for (int k = 0; k < nr / per_pixel; ++k) {
        float e = 0;
        for (int c = 0; c < 3; ++c) {
          const float d = m_pixel_pred[size_t(k) * 3 + c] - target[size_t(k) * per_pixel * 3 + c];
          e += d * d / 3.0f;
        }
        m_error_map.record(rays.cell[size_t(r0 + k * per_pixel)], e);
      }
    }
    r0 = r1;
  }
  stats.seconds_train = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_marched).count();
  finish_step(&stats, ns > 0, loss, sq_err, n_rays, t_start);
  m_pixels_trained += n_rays / per_pixel;
  m_model->set_render_pixel_rays(pixel_rays_now());  // renders follow the training's pixels

  // 5. Batch sizing and the occupancy grid.
  m_samples_per_ray = 0.8 * m_samples_per_ray + 0.2 * std::max(1.0, double(ns) / double(n_rays));
  if (m_options.occupancy_refresh_at(m_step)) {
    const auto t_grid = std::chrono::steady_clock::now();
    const float fraction = m_step < m_options.occupancy_warmup ? 1.0f : m_options.occupancy_fraction;
    model.grid().set_threshold_cap(m_options.occupancy_threshold_at(m_step));
    model.update_grid(mix_seeds(step_seed, 0xC0FFEE), m_options.occupancy_decay, fraction);
    stats.seconds_grid = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_grid).count();
    stats.seconds += stats.seconds_grid;
    m_seconds += stats.seconds_grid;
  }
  return stats;
}

StepStats Trainer::step_hierarchical() {
  const auto t_start = std::chrono::steady_clock::now();
  StepStats stats;
  NerfModel& model = *m_model;
  const Field& field = model.field();
  const FieldSampling& fs = model.sampling();
  const int n_rays = int(std::clamp<int64_t>(m_options.target_samples / (fs.n_coarse + fs.n_fine), 1,
                                             std::max(1, m_options.hierarchical_max_rays)));
  const uint64_t step_seed = mix_seeds(m_options.seed, uint64_t(m_step));
  const TrainingRays rays = sample_training_rays(*m_dataset, m_options, n_rays, step_seed, ErrorMap());
  const SampleBuffer coarse_all = model.coarse_samples(rays.origins.data(), rays.dirs.data(), n_rays,
                                                       float(m_dataset->near), true, mix_seeds(step_seed, 0xC0A25Eull));

  // In chunks of whole rays (about kChunkEvaluations network evaluations each: the fine pass's
  // forward context is ~13 kB per sample at the default width): coarse forward, composite,
  // loss, backward into the coarse copy's gradient; fine samples from the coarse weights (no
  // gradient flows through their placement, as in the paper); fine forward, composite, loss,
  // backward into the field's gradient.
  constexpr int kChunkEvaluations = 1 << 13;
  const int chunk_rays = std::max(1, kChunkEvaluations / fs.evaluations_per_ray());
  clear_stale_gradient();
  float* grads_fine = m_grads.data();
  float* grads_coarse = m_grads.data() + field.n_params();
  double loss_coarse = 0, loss_fine = 0, sq_coarse = 0, sq_fine = 0;
  int64_t n_evaluations = 0;
  std::vector<float> pos, sdir, weights;
  for (int r0 = 0; r0 < n_rays; r0 += chunk_rays) {
    const int r1 = std::min(n_rays, r0 + chunk_rays), nr = r1 - r0;
    // This chunk's coarse samples as their own buffer (offsets from 0).
    SampleBuffer coarse;
    const int64_t s0 = coarse_all.offsets[size_t(r0)], s1 = coarse_all.offsets[size_t(r1)];
    coarse.offsets.resize(size_t(nr) + 1);
    for (int k = 0; k <= nr; ++k) coarse.offsets[size_t(k)] = coarse_all.offsets[size_t(r0 + k)] - s0;
    coarse.t0.assign(coarse_all.t0.begin() + s0, coarse_all.t0.begin() + s1);
    coarse.t1.assign(coarse_all.t1.begin() + s0, coarse_all.t1.begin() + s1);
    coarse.t.assign(coarse_all.t.begin() + s0, coarse_all.t.begin() + s1);
    const std::vector<float> target = flatten(rays.target, size_t(r0), size_t(nr));
    const std::vector<float> bg = flatten(rays.background, size_t(r0), size_t(nr));
    weights.resize(size_t(coarse.n_samples()));
    model.sample_inputs(coarse, rays.origins.data() + r0, rays.dirs.data() + r0, &pos, &sdir);
    SampleConditioning ray_cond;
    if (field.conditioning().uses_image()) ray_cond.image = rays.image.data() + r0;
    train_chunk(coarse.view(), pos.data(), sdir.data(), ray_cond, nullptr, nullptr, model.coarse_params(), grads_coarse, target.data(), bg.data(),
                n_rays, &loss_coarse, &sq_coarse, weights.data());
    const SampleBuffer fine =
        model.fine_samples(coarse, weights.data(), true, mix_seeds(step_seed ^ 0xF12Eull, uint64_t(r0)));
    model.sample_inputs(fine, rays.origins.data() + r0, rays.dirs.data() + r0, &pos, &sdir);
    train_chunk(fine.view(), pos.data(), sdir.data(), ray_cond, nullptr, nullptr, model.params().data(), grads_fine, target.data(), bg.data(),
                n_rays, &loss_fine, &sq_fine, nullptr);
    n_evaluations += coarse.n_samples() + fine.n_samples();
  }
  // The fine render is the model's image: its error is what the step reports.
  stats.samples = stats.marched = n_evaluations;
  finish_step(&stats, n_evaluations > 0, loss_coarse + loss_fine, sq_coarse + sq_fine, n_rays, t_start);
  m_pixels_trained += n_rays;
  stats.loss = sq_fine / (3.0 * n_rays);
  stats.psnr = psnr_from_mse(stats.loss);
  m_samples_per_ray = double(n_evaluations) / n_rays;
  return stats;
}

}  // namespace pleno
