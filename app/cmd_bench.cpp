// pleno bench DATA: trains once and evaluates the whole test split at each wall-clock budget
// (evaluation time excluded from the training clock), beside the published reference rows.
#include <sys/resource.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <cstdio>
#include <memory>
#include <sstream>

#include "app/commands.h"
#include "app/progress.h"
#include "app/training_options.h"
#include "core/nerf/field.h"
#include "core/data/dataset_io.h"
#include "core/util/error.h"
#include "core/nerf/evaluate.h"
#include "core/util/file_util.h"
#include "core/image/image_io.h"
#include "core/util/log.h"
#include "core/nerf/resolved_config.h"
#include "core/image/plot.h"
#include "core/util/thread_pool.h"
#include "core/nerf/snapshot.h"
#include "core/nerf/trainer.h"

namespace pleno::app {

namespace {

struct BenchArgs {
  std::string data, model = "ngp", out = "runs/bench", budgets = "15,60,300";
  std::string steps;            // step checkpoints instead of second budgets ("250,500,1000")
  std::string trainer_json;     // merged over the trainer options (experiments: any TrainerOptions key)
  int64_t batch = kCommandBatch;
  int max_views = 0, downscale = 1, threads = 0;
  int train_views = 0;  // also evaluate this many training views (how much better they fit: over-fitting)
  bool save = false;    // write the final snapshot to OUT/snapshot.pleno
  uint64_t seed = 0;
  std::string scene = "auto";
  int appearance = -1;
  bool json = false;
  bool skip_missing = false;
};

struct BenchRow {
  double seconds, psnr, ssim, samples_per_second, samples_per_ray, peak_memory_mb, render_seconds;
  int64_t steps;
  double train_samples_per_ray;  // marched per training ray (the trainer's running mean)
  double space_skipped;          // share of the scene box the occupancy grid marks empty
  double train_psnr;             // of --train-views training views, spread over the split (NaN without)
};

double peak_memory_mb() {
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  return ru.ru_maxrss / 1024.0;
}

std::vector<double> parse_budgets(const std::string& s) {
  std::vector<double> out;
  std::stringstream ss(s);
  std::string item;
  while (std::getline(ss, item, ',')) {
    try {
      double v = std::stod(item);
      if (!(v > 0)) throw std::invalid_argument("");
      out.push_back(v);
    } catch (const std::exception&) {
      throw UsageError("--budgets / --steps: expected positive numbers separated by commas, got \"" + s + "\"");
    }
  }
  if (out.empty()) throw UsageError("--budgets: expected at least one budget");
  std::sort(out.begin(), out.end());
  return out;
}

// Published test PSNR on the full-resolution (800x800) lego, for orientation beside Pleno's
// half-resolution protocol (the dataset README's reference/lego_curves.csv): instant-ngp on an
// RTX 3090 (Mueller et al. 2022; its steps estimated from its ~113 steps/s) and nerfacc's
// instant-ngp example (20k steps of 2^18 samples, TITAN RTX). And one measured here, on Pleno's
// own protocol (lego_half, 20 test views spread over the split): instant-ngp's recipe written
// independently in PyTorch (bench/reference/ngp_torch.py, 2^18 samples a step, instant-ngp's
// march and occupancy refresh; bench/RESULTS.md), steps only (its seconds are PyTorch's on a
// CPU, not a reference for time).
struct ReferencePoint {
  const char* system;
  double seconds, steps, psnr;
};
constexpr const char* kInstantNgp = "Instant-NGP, RTX 3090 (published)";
constexpr const char* kNerfacc = "nerfacc instant-ngp, TITAN RTX (published)";
constexpr const char* kTorchRecipe = "instant-ngp recipe in PyTorch, lego_half (measured)";
constexpr ReferencePoint kLegoReference[] = {
    {kInstantNgp, 1, 0, 18.8},      {kInstantNgp, 5, 565, 30.1},    {kInstantNgp, 15, 1700, 33.7},
    {kInstantNgp, 60, 6800, 35.6},  {kInstantNgp, 300, 34000, 36.4}, {kNerfacc, 288, 20000, 35.67},
    {kTorchRecipe, 0, 250, 25.51},  {kTorchRecipe, 0, 500, 27.96}, {kTorchRecipe, 0, 1000, 29.94},
};

// A reference curve at `steps` (log-linear between its points; NaN outside them, except the last
// value after the published curve's last point), for the per-step comparison.
double reference_psnr_at_steps(const char* system, double steps) {
  const ReferencePoint* prev = nullptr;
  for (const auto& p : kLegoReference) {
    if (p.steps <= 0 || std::string(p.system) != system) continue;
    if (steps <= p.steps) {
      if (!prev) return steps == p.steps ? p.psnr : std::nan("");
      const double x = std::log(steps / prev->steps) / std::log(p.steps / prev->steps);
      return prev->psnr + x * (p.psnr - prev->psnr);
    }
    prev = &p;
  }
  if (!prev || std::string(system) != kInstantNgp) return std::nan("");
  return prev->psnr;
}

void write_psnr_plots(const std::string& out, const std::vector<BenchRow>& rows, const std::string& model,
                      bool lego) {
  for (const bool by_steps : {false, true}) {
    PlotSeries ours;
    ours.name = "Pleno " + model + ", 2 CPU cores";
    ours.markers = true;
    for (const auto& r : rows) {
      ours.x.push_back(by_steps ? double(r.steps) : r.seconds);
      ours.y.push_back(r.psnr);
    }
    std::vector<PlotSeries> series{ours};
    if (lego) {
      for (const char* system : {kInstantNgp, kNerfacc, kTorchRecipe}) {
        PlotSeries ref;
        ref.name = system;
        ref.markers = true;
        for (const auto& p : kLegoReference) {
          if (std::string(p.system) != system || (by_steps ? p.steps <= 0 : p.seconds <= 0)) continue;
          ref.x.push_back(by_steps ? p.steps : p.seconds);
          ref.y.push_back(p.psnr);
        }
        if (!ref.x.empty()) series.push_back(ref);
      }
    }
    PlotOptions o;
    o.title = by_steps ? "Test PSNR against training steps" : "Test PSNR against training time";
    if (lego) o.title += " (published: full-resolution lego)";
    o.x_label = by_steps ? "training steps" : "training seconds";
    o.y_label = "PSNR (dB)";
    o.log_x = true;
    write_png(out + (by_steps ? "/bench_psnr_steps.png" : "/bench_psnr.png"), plot_lines(series, o));
  }
}

int run_bench(const BenchArgs& a) {
  const bool by_steps = !a.steps.empty();
  const std::vector<double> budgets = parse_budgets(by_steps ? a.steps : a.budgets);
  if (a.threads > 0) ThreadPool::set_global_threads(a.threads);
  DatasetOptions dopts;
  dopts.downscale = a.downscale;
  dopts.skip_missing_images = a.skip_missing;
  auto data = std::make_shared<const Dataset>(load_dataset(a.data, dopts));
  const std::vector<View>& views = data->test.empty() ? data->val : data->test;
  if (views.empty()) throw Error(error_text(a.data, "test", "the dataset has no test or val views to evaluate"));
  TrainerOptions o = trainer_options({a.model, a.batch, 0.0f, a.seed, a.scene, a.appearance});
  // The learning-rate schedule spans the whole run: up to the last budget.
  if (by_steps)
    o.budget_steps = int64_t(std::llround(budgets.back()));
  else
    o.budget_seconds = budgets.back();
  if (!a.trainer_json.empty()) {
    nlohmann::json j = o.to_json();
    try {
      j.merge_patch(nlohmann::json::parse(a.trainer_json));
    } catch (const nlohmann::json::exception& e) {
      throw UsageError(std::string("--trainer: expected a JSON object of trainer options: ") + e.what());
    }
    o = TrainerOptions::from_json(j);
  }
  Trainer trainer(data, o);
  for (const std::string& l : resolve_training_config(trainer).lines) log_info("config: " + l);
  std::vector<BenchRow> rows;
  double train_seconds = 0;
  int64_t samples = 0, marched = 0;
  double phase[4] = {0, 0, 0, 0};  // march, forward + backward, optimiser, occupancy refresh
  for (double budget : budgets) {
    while (by_steps ? double(trainer.steps()) < budget : train_seconds < budget) {
      StepStats s = trainer.step();
      train_seconds += s.seconds;
      samples += s.samples;
      marched += s.marched;
      phase[0] += s.seconds_march;
      phase[1] += s.seconds_train;
      phase[2] += s.seconds_optimizer;
      phase[3] += s.seconds_grid;
    }
    EvalOptions eo;
    eo.max_views = a.max_views;
    eo.progress = eval_progress(strprintf(by_steps ? "%.0f steps: evaluating" : "%.0f s: evaluating", budget));
    EvalResult er = evaluate(trainer.eval_model(), *data, views, eo);
    double train_psnr = std::nan("");
    if (a.train_views > 0) {
      EvalOptions to = eo;
      to.max_views = a.train_views;
      to.progress = eval_progress(strprintf(by_steps ? "%.0f steps: evaluating training views" : "%.0f s: evaluating training views", budget));
      train_psnr = evaluate(trainer.eval_model(), *data, data->train, to).mean_psnr;
    }
    rows.push_back({train_seconds, er.mean_psnr, er.mean_ssim, samples / train_seconds, er.mean_samples_per_ray,
                    peak_memory_mb(), er.mean_render_seconds, trainer.steps(), trainer.mean_samples_per_ray(),
                    1.0 - trainer.model().grid().occupied_fraction(), train_psnr});
    std::fprintf(stderr, "%.1f s: %lld steps, test PSNR %.2f dB, SSIM %.4f, %.2fM trained samples/s%s\n", train_seconds,
                 (long long)trainer.steps(), er.mean_psnr, er.mean_ssim, samples / train_seconds / 1e6,
                 a.train_views > 0 ? strprintf(" (training views: %.2f dB)", train_psnr).c_str() : "");
    const double per_step = 1e3 / double(std::max<int64_t>(1, trainer.steps()));
    std::fprintf(stderr,
                 "  per step so far: march %.1f ms (density pass over %.2fx the trained samples), forward+backward "
                 "%.1f ms (%.2fM samples/s), optimiser %.1f ms, occupancy refresh %.1f ms\n",
                 phase[0] * per_step, double(marched) / double(std::max<int64_t>(1, samples)), phase[1] * per_step,
                 double(samples) / std::max(1e-9, phase[1]) / 1e6, phase[2] * per_step, phase[3] * per_step);
  }

  // samples/ray: test renders (train: marched per training ray); space skipped: share of the box
  // the occupancy grid marks empty.
  std::string md = "| system | budget (s) | steps | PSNR (dB) | SSIM | samples/s | samples/ray (train) | space skipped | peak memory (MB) | render s/view |\n"
                   "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n";
  for (const auto& r : rows)
    md += strprintf("| Pleno %s (2 CPU cores) | %.0f | %lld | %.2f | %.4f | %.2fM | %.1f (%.1f) | %.1f%% | %.0f | %.2f |\n",
                    a.model.c_str(), r.seconds, (long long)r.steps, r.psnr, r.ssim, r.samples_per_second / 1e6,
                    r.samples_per_ray, r.train_samples_per_ray, 100.0 * r.space_skipped, r.peak_memory_mb,
                    r.render_seconds);
  md += "| NeRF (Mildenhall 2020), 800x800 lego | 1-2 days, V100 | | 32.54 | | | | | | |\n"
        "| Instant-NGP, 800x800 lego | 1 / 5 / 15 / 60 / 300, RTX 3090 | | 18.8 / 30.1 / 33.7 / 35.6 / 36.4 | | | | | | |\n"
        "| Plenoxels, 800x800 lego | ~660, GPU | | 34.1 | | | | | | |\n"
        "| TensoRF, 800x800 lego | ~1020, GPU | | 36.46 | | | | | | |\n"
        "| 3D Gaussian Splatting, 800x800 lego | A6000 | | 35.78 | | | | | | |\n";
  std::printf("%s", md.c_str());

  std::string csv =
      "seconds,steps,psnr,ssim,samples_per_second,samples_per_ray,train_samples_per_ray,space_skipped,peak_memory_mb,"
      "render_seconds_per_view,train_view_psnr\n";
  nlohmann::json results = nlohmann::json::array();
  for (const auto& r : rows) {
    csv += strprintf("%.2f,%lld,%.4f,%.5f,%.0f,%.2f,%.2f,%.4f,%.1f,%.3f,%s\n", r.seconds, (long long)r.steps, r.psnr,
                     r.ssim, r.samples_per_second, r.samples_per_ray, r.train_samples_per_ray, r.space_skipped,
                     r.peak_memory_mb, r.render_seconds,
                     std::isnan(r.train_psnr) ? "" : strprintf("%.4f", r.train_psnr).c_str());
    nlohmann::json row = {{"seconds", r.seconds}, {"steps", r.steps}, {"psnr", r.psnr}, {"ssim", r.ssim},
                          {"samples_per_second", r.samples_per_second}, {"samples_per_ray", r.samples_per_ray},
                          {"peak_memory_mb", r.peak_memory_mb}, {"render_seconds_per_view", r.render_seconds},
                          {"train_samples_per_ray", r.train_samples_per_ray}, {"space_skipped", r.space_skipped}};
    if (!std::isnan(r.train_psnr)) row["train_view_psnr"] = r.train_psnr;
    results.push_back(row);
  }
  nlohmann::json summary = {{"model", a.model}, {"dataset", a.data}, {"test_views", views.size()}, {"results", results}};
  if (a.save) save_snapshot(a.out + "/snapshot.pleno", trainer.snapshot());
  write_file_atomic(a.out + "/bench.md", md);
  write_file_atomic(a.out + "/bench.csv", csv);
  write_file_atomic(a.out + "/bench.json", summary.dump(2) + "\n");
  const std::string folder = std::filesystem::path(a.data).filename().string();
  const bool lego = folder.find("lego") != std::string::npos;
  write_psnr_plots(a.out, rows, a.model, lego);
  if (lego)
    for (const auto& r : rows) {
      const double ref = reference_psnr_at_steps(kInstantNgp, double(r.steps));
      const double torch = reference_psnr_at_steps(kTorchRecipe, double(r.steps));
      std::string line = strprintf("at %lld steps: %.2f dB; ", (long long)r.steps, r.psnr);
      line += std::isnan(ref) ? std::string("the published instant-ngp curve starts at 565 steps")
                              : strprintf("published instant-ngp curve (full-resolution lego, steps estimated) %.2f dB", ref);
      if (!std::isnan(torch))
        line += strprintf("; instant-ngp's recipe measured on lego_half (PyTorch, 2^18 samples a step) %.2f dB", torch);
      std::printf("%s\n", line.c_str());
    }
  std::printf("wrote %s/bench.md, bench.csv, bench.json, bench_psnr.png and bench_psnr_steps.png\n", a.out.c_str());
  if (a.json) std::printf("%s\n", nlohmann::json({{"model", a.model}, {"results", results}}).dump().c_str());
  return 0;
}

}  // namespace

Action add_bench_command(CLI::App& root) {
  auto a = std::make_shared<BenchArgs>();
  CLI::App* sub = root.add_subcommand("bench", "Train once and evaluate the full test split at wall-clock budgets");
  sub->add_option("DATA", a->data, "Dataset folder or builtin:default")->required();
  sub->add_option("--budgets", a->budgets, "Training seconds at which to evaluate, comma separated")->capture_default_str();
  sub->add_option("--steps", a->steps, "Training steps at which to evaluate, comma separated (instead of --budgets)");
  sub->add_option("--trainer", a->trainer_json,
                  "JSON object merged over the trainer options, e.g. '{\"compact\": false}' (see the resolved config)");
  sub->add_option("--model", a->model, "Model (ngp: hash grid, the default; nerf: the original MLP)")->check(CLI::IsMember(field_models()))->capture_default_str();
  sub->add_option("--out", a->out, "Output folder")->capture_default_str();
  sub->add_option("--batch", a->batch, "Target samples per step")->capture_default_str();
  sub->add_option("--appearance", a->appearance,
                  "Per-image appearance embedding: -1 auto (off for now, with the reason in the resolved config), 0 off, D numbers per "
                  "training image (ngp)")
      ->check(CLI::Range(-1, 256))
      ->capture_default_str();
  sub->add_option("--max-views", a->max_views, "Evaluate at most this many test views, spread evenly over the split (0: all)");
  sub->add_option("--train-views", a->train_views,
                  "Also evaluate N training views, spread over the split, at each checkpoint (the gap to the test views shows over-fitting)")
      ->check(CLI::NonNegativeNumber);
  sub->add_flag("--save", a->save, "Write the final snapshot to OUT/snapshot.pleno");
  sub->add_option("--downscale", a->downscale, "Downscale images by this factor")->check(CLI::Range(1, 64));
  sub->add_option("--threads", a->threads, "Worker threads (0: all cores)");
  sub->add_option("--seed", a->seed, "Random seed");
  sub->add_option("--scene", a->scene, "Scene kind: auto, object, unbounded or forward (as pleno train)")
      ->check(CLI::IsMember(scene_kinds()))
      ->capture_default_str();
  sub->add_flag("--json", a->json, "Last stdout line: a JSON object with the results");
  sub->add_flag("--skip-missing", a->skip_missing,
                "Skip frames whose image file does not exist (instant-ngp / nerfstudio; default: an error)");
  return [a] { return run_bench(*a); };
}

}  // namespace pleno::app
