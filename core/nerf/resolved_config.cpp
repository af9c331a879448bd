#include "core/nerf/resolved_config.h"

#include <algorithm>
#include <map>
#include <string>

#include "core/util/log.h"
#include "core/nerf/trainer.h"

namespace pleno {

namespace {

// A float as the shortest double that prints back to it (0.01f is 0.01, not 0.009999999776).
double tidy(float f) { return std::stod(strprintf("%.7g", double(f))); }

// How a training pixel is rendered (TrainerOptions::pixel_rays, pixel_jitter, pixel_rays_epochs).
std::string pixel_rays_text(const TrainerOptions& o) {
  const std::string one = strprintf("one ray a pixel within %g of its width around the centre", tidy(o.pixel_jitter));
  if (o.pixel_rays == 1) return "; " + one;
  const int side = pixel_rays_side(o.pixel_rays);
  const std::string several =
      strprintf("%d rays a pixel, one inside each cell of a %dx%d grid over it, their mean against the photo (renders "
                "average the same %d)",
                o.pixel_rays, side, side, o.pixel_rays);
  if (!(o.pixel_rays_epochs > 0)) return "; " + several;
  return "; " + one + strprintf(" until the run has trained %g pixels per training pixel, then ", tidy(o.pixel_rays_epochs)) +
         several;
}

const char* camera_model_name(CameraModel m) {
  switch (m) {
    case CameraModel::kPinhole: return "pinhole";
    case CameraModel::kOpenCV: return "opencv";
    case CameraModel::kFisheye: return "fisheye";
  }
  return "?";
}

}  // namespace

ResolvedConfig resolve_training_config(const Trainer& trainer) {
  const Dataset& ds = trainer.dataset();
  const NerfModel& model = trainer.model();
  const TrainerOptions& o = trainer.options();
  ResolvedConfig r;
  nlohmann::json& j = r.json;
  auto line = [&](const std::string& s) { r.lines.push_back(s); };

  // Cameras: which lens models the rays need.
  std::map<std::string, int> models;
  int distorted = 0, rgba = 0, sizes_differ = 0;
  std::vector<const View*> all;
  for (const auto* split : {&ds.train, &ds.val, &ds.test})
    for (const View& v : *split) all.push_back(&v);
  for (const View* v : all) {
    const bool lens = v->intrinsics.model != CameraModel::kPinhole && !v->intrinsics.distortion.is_zero();
    ++models[lens ? camera_model_name(v->intrinsics.model) : "pinhole"];
    distorted += lens;
    rgba += v->channels() == 4;
    sizes_differ += v->width() != all.front()->width() || v->height() != all.front()->height();
  }
  j["dataset"] = {{"source", ds.source},
                  {"train_views", ds.train.size()},
                  {"val_views", ds.val.size()},
                  {"test_views", ds.test.size()},
                  {"aabb", {ds.aabb.min().x(), ds.aabb.min().y(), ds.aabb.min().z(), ds.aabb.max().x(),
                            ds.aabb.max().y(), ds.aabb.max().z()}},
                  {"aabb_scale", ds.aabb_scale},
                  {"near", ds.near},
                  {"camera_models", models}};
  line(strprintf("dataset: %zu train / %zu test views, box [%.3g, %.3g] x [%.3g, %.3g] x [%.3g, %.3g], aabb_scale %g",
                 ds.train.size(), ds.test.size(), ds.aabb.min().x(), ds.aabb.max().x(), ds.aabb.min().y(),
                 ds.aabb.max().y(), ds.aabb.min().z(), ds.aabb.max().z(), ds.aabb_scale));
  // Scene kind: how world space maps onto the field.
  const SceneChoice& sc = trainer.scene_choice();
  const SceneSpace& space = model.space();
  j["scene"] = {{"requested", sc.requested}, {"type", space.type}, {"reason", sc.reason},
                {"evidence", sc.evidence}, {"space", space.to_json()}};
  line(strprintf("scene: %s (%s%s)", space.type.c_str(), sc.requested == "auto" ? "auto: " : "", sc.reason.c_str()));
  if (space.contracted()) {
    line(strprintf("contraction: used, L-infinity around (%.3g, %.3g, %.3g), inner cube half-side %.3g world units "
                   "kept as it is, everything beyond squeezed into the shell out to half-side 2 (the field's and the "
                   "grid's box); steps %.4g world units inside, %.4g contracted units outside (linear in disparity, "
                   "~%.0f steps to infinity), marching ends at %g inner radii",
                   space.centre.x(), space.centre.y(), space.centre.z(), space.radius, model.step_size(),
                   space.outer_step, 1.0 / space.outer_step, double(SceneSpace::kFar)));
  } else {
    line("contraction: left out (bounded object: the field covers the scene box and nothing outside it)");
  }
  if (distorted == 0) {
    line("lens distortion: left out (every camera is an undistorted pinhole: rays are generated in closed form)");
  } else {
    line(strprintf("lens distortion: used for %d of %zu views (rays undistorted per pixel)", distorted, all.size()));
  }
  if (sizes_differ) line(strprintf("image sizes: %d views differ from the first (per-view intrinsics)", sizes_differ));

  // Background.
  const bool random_bg = o.random_background && rgba > 0;
  j["random_background"] = random_bg;
  if (rgba == 0)
    line("random background: left out (no view has an alpha channel)");
  else
    line(random_bg ? "random background: used while training (RGBA views; evaluation composites on the dataset's "
                     "background)"
                   : "random background: off (asked), RGBA views train on the dataset's background");

  // Pixel selection.
  const bool error_map = o.error_map_resolution > 0 && !model.hierarchical();
  j["pixel_selection"] = error_map ? nlohmann::json{{"type", "error_map"},
                                                    {"cells_per_side", o.error_map_resolution},
                                                    {"uniform_share", tidy(o.error_map_uniform)}}
                                   : nlohmann::json{{"type", "uniform"}};
  j["pixel_selection"]["jitter"] = tidy(o.pixel_jitter);
  j["pixel_selection"]["rays_per_pixel"] = o.pixel_rays;
  j["pixel_selection"]["rays_per_pixel_after_epochs"] = tidy(o.pixel_rays_epochs);
  line((error_map ? strprintf("pixel selection: by error (%dx%d cells per view, %.0f%% of the rays uniform)",
                              o.error_map_resolution, o.error_map_resolution, 100.0 * o.error_map_uniform)
                  : std::string("pixel selection: uniform over the training views (error map off)")) +
       pixel_rays_text(o));

  // Field.
  const nlohmann::json field = model.field().config();
  j["model"] = o.model;
  j["field"] = field;
  j["field_params"] = model.params().size();
  line(strprintf("model: %s, %zu parameters", o.model.c_str(), model.params().size()));
  line(model.field().view_dependent() ? "view dependence: used (colour depends on the direction)"
                                      : "view dependence: left out (turned off: colour ignores the direction)");
  const AppearanceChoice& app = trainer.appearance_choice();
  j["appearance_embedding"] = {{"requested", app.requested}, {"dim", app.dim}, {"n_images", app.n_images},
                               {"reason", app.reason}};
  line(app.dim > 0 ? strprintf("appearance embedding: used, %d numbers per training image (%d images) into the colour "
                               "network; novel views and evaluation use their mean (%s)",
                               app.dim, app.n_images, app.reason.c_str())
                   : strprintf("appearance embedding: left out (%s)", app.reason.c_str()));

  // Sampling.
  if (model.hierarchical()) {
    // No grid and no marching step: every ray is sampled over its whole interval in the box.
    const FieldSampling& fs = model.sampling();
    const int rays = int(std::clamp<int64_t>(o.target_samples / (fs.n_coarse + fs.n_fine), 1,
                                             std::max(1, o.hierarchical_max_rays)));
    j["sampling"] = {{"type", "hierarchical"}, {"n_coarse", fs.n_coarse}, {"n_fine", fs.n_fine},
                     {"pdf_epsilon", tidy(fs.pdf_epsilon)}};
    line(strprintf("sampling: hierarchical, %d coarse (stratified, coarse network) + %d fine (inverse CDF) per ray; "
                   "occupancy grid left out (no empty-space skipping)",
                   fs.n_coarse, fs.n_fine));
    j["batch"] = {{"rays", rays}, {"samples_per_ray", fs.n_coarse + fs.n_fine},
                  {"network_evaluations_per_ray", fs.evaluations_per_ray()},
                  {"transmittance_stop", tidy(o.transmittance_stop)}};
    line(strprintf("batch: %d rays per step (%d samples, %d network evaluations each)", rays,
                   fs.n_coarse + fs.n_fine, fs.evaluations_per_ray()));
  } else {
    const OccupancyGrid& grid = model.grid();
    j["occupancy"] = {{"resolution", grid.resolution()},
                      {"cascades", grid.cascades()},
                      {"update_every", o.occupancy_every},
                      {"update_every_late", o.occupancy_every_late},
                      {"warmup_steps", o.occupancy_warmup},
                      {"random_fraction", tidy(o.occupancy_fraction)},
                      {"from_training_samples", o.occupancy_from_samples},
                      {"decay", tidy(o.occupancy_decay)},
                      {"threshold", tidy(o.occupancy_threshold)},
                      {"threshold_early", tidy(o.occupancy_threshold_early)},
                      {"early_steps", o.occupancy_early_steps}};
    j["step_size"] = tidy(model.step_size());
    j["march_steps"] = o.march_steps;
    j["render_march_steps"] = model.render_march_steps();
    line(strprintf("occupancy grid: %d^3, %d cascade%s%s; step %.4g world units (%d steps along the %s diagonal%s)",
                   grid.resolution(), grid.cascades(), grid.cascades() == 1 ? "" : "s",
                   grid.cascades() > 1          ? ""
                   : model.space().contracted() ? " (no cascades: contracted space is one cube)"
                                                : " (no cascades: bounded object, aabb_scale 1)",
                   model.step_size(), o.march_steps,
                   model.space().contracted() ? "inner region's" : grid.cascades() == 1 ? "box's" : "inner cube's",
                   o.march_steps == NerfModel::kInstantNgpMarchSteps ? ", as instant-ngp" : ""));
    line(strprintf("rendering (evaluation, export; the viewer's live view marches at the training step): %d steps "
                   "along the diagonal%s",
                   model.render_march_steps(),
                   model.render_march_steps() > o.march_steps
                       ? " (instant-ngp's step: a finer quadrature of the field trained at the coarser one)"
                       : " (the training step)"));
    line(strprintf("occupancy refresh: every %d steps%s, every cell for the first %d steps, then %.3g of the cells at "
                   "random%s (decay %g); a cell is sampled when a step of instant-ngp's length there is %.3g opaque "
                   "or more (or above the mean)%s",
                   o.occupancy_early_steps > 0 ? o.occupancy_every : o.occupancy_every_late,
                   o.occupancy_every_late != o.occupancy_every && o.occupancy_early_steps > 0
                       ? strprintf(" (every %d from step %lld)", o.occupancy_every_late,
                                   static_cast<long long>(o.occupancy_early_steps)).c_str()
                       : "",
                   o.occupancy_warmup, o.occupancy_fraction,
                   o.occupancy_from_samples && o.compact ? " and the compaction pass's densities" : "", o.occupancy_decay,
                   o.occupancy_threshold,
                   o.occupancy_threshold == OccupancyGrid::kMaxThreshold ? " (instant-ngp's 1%)" : ""));
    if (o.occupancy_early_steps > 0 && o.occupancy_threshold_early != o.occupancy_threshold)
      line(strprintf("occupancy threshold: %.3g for the first %lld steps (a young field's noise kept out of the "
                     "march, so more rays fit a step), then %.3g",
                     o.occupancy_threshold_early, static_cast<long long>(o.occupancy_early_steps),
                     o.occupancy_threshold));
    j["batch"] = {{"target_samples", o.target_samples}, {"counts", o.compact ? "trained" : "marched"},
                  {"max_rays", o.max_rays}, {"max_samples_per_ray", o.max_samples_per_ray},
                  {"transmittance_stop", tidy(o.transmittance_stop)}, {"compact", o.compact}};
    line(strprintf("batch: %lld %s samples per step (at most %d rays); rays stop at transmittance %g",
                   static_cast<long long>(o.target_samples), o.compact ? "trained" : "marched", o.max_rays,
                   o.transmittance_stop));
    line(o.compact ? "compaction: used (a density-only pass finds where each ray becomes opaque; only the samples "
                     "before it are trained)"
                   : "compaction: off (asked): every marched sample is trained");
  }
  j["optimiser"] = {{"lr", tidy(o.lr)}, {"beta1", tidy(o.beta1)}, {"beta2", tidy(o.beta2)}, {"eps", tidy(o.eps)},
                    {"weight_decay", tidy(o.weight_decay)}};
  line(strprintf("optimiser: Adam lr %g, betas %g / %g, weight decay %g (MLP weights only)", o.lr, o.beta1, o.beta2,
                 o.weight_decay));
  j["loss"] = to_json(o.loss);
  line(o.loss.type == LossType::kL2 ? "loss: L2 (mean squared error of the rendered colour)"
                                    : strprintf("loss: Huber, delta %g", o.loss.huber_delta));
  const bool budget = o.budget_steps > 0 || o.budget_seconds > 0;
  j["schedule"] = {{"budget_steps", o.budget_steps}, {"budget_seconds", o.budget_seconds},
                   {"warmup_steps", o.lr_warmup_steps}, {"decay_start", tidy(o.lr_decay_start)},
                   {"final_factor", tidy(o.lr_final_factor)}, {"decay_min_step", o.lr_decay_min_step}};
  std::string budget_text = o.budget_steps > 0 ? strprintf("%lld steps", static_cast<long long>(o.budget_steps)) : "";
  if (o.budget_seconds > 0)
    budget_text += (budget_text.empty() ? "" : " or ") + strprintf("%g s of training", o.budget_seconds);
  const std::string warm = o.lr_warmup_steps > 0 ? strprintf("linear warm-up from 1%% over %d steps, ", o.lr_warmup_steps)
                                                  : std::string("no warm-up, ");
  line(budget && o.lr_final_factor != 1.0f ? strprintf("learning rate: %sconstant until %.0f%% of the budget (%s) and step %lld "
                          "(shorter runs never decay), then exponential decay to x%g at its end",
                          warm.c_str(), 100.0 * o.lr_decay_start, budget_text.c_str(),
                          static_cast<long long>(o.lr_decay_min_step), o.lr_final_factor)
              : strprintf("learning rate: %sthen constant (%s)", warm.c_str(),
                          budget ? "lr_final_factor 1: no decay" : "no budget, so no decay"));
  j["ema_decay"] = tidy(o.ema_decay);
  line(o.ema_decay > 0 ? strprintf("evaluation: the parameters' moving average (decay %g; renders and test PSNR use it)",
                                   o.ema_decay)
                       : "evaluation: the trained parameters (no moving average)");
  return r;
}

}  // namespace pleno
