#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>

#include "app/commands.h"
#include "app/progress.h"
#include "app/train_run.h"
#include "core/data/dataset_io.h"
#include "core/util/error.h"
#include "core/nerf/evaluate.h"
#include "core/nerf/field.h"
#include "core/util/file_util.h"
#include "core/util/log.h"
#include "core/nerf/resolved_config.h"
#include "core/util/thread_pool.h"
#include "core/nerf/trainer.h"

namespace pleno::app {

namespace {

struct LogRow {
  double seconds;
  int64_t step;
  double loss, train_psnr;
  double test_psnr, test_ssim;  // NaN when not evaluated at this row
  double samples_per_second, samples_per_ray;
};

void write_metrics(const std::string& dir, const std::vector<LogRow>& rows, const nlohmann::json& summary) {
  std::string csv = "seconds,step,loss,train_psnr,test_psnr,test_ssim,samples_per_second,samples_per_ray\n";
  nlohmann::json log = nlohmann::json::array();
  for (const auto& r : rows) {
    csv += strprintf("%.3f,%lld,%.6g,%.4f,%s,%s,%.0f,%.2f\n", r.seconds, (long long)r.step, r.loss, r.train_psnr,
                     std::isnan(r.test_psnr) ? "" : strprintf("%.4f", r.test_psnr).c_str(),
                     std::isnan(r.test_ssim) ? "" : strprintf("%.5f", r.test_ssim).c_str(), r.samples_per_second,
                     r.samples_per_ray);
    nlohmann::json j = {{"seconds", r.seconds}, {"step", r.step}, {"loss", r.loss}, {"train_psnr", r.train_psnr},
                        {"samples_per_second", r.samples_per_second}, {"samples_per_ray", r.samples_per_ray}};
    if (!std::isnan(r.test_psnr)) {
      j["test_psnr"] = r.test_psnr;
      j["test_ssim"] = r.test_ssim;
    }
    log.push_back(j);
  }
  write_file_atomic(dir + "/metrics.csv", csv);
  nlohmann::json all = summary;
  all["log"] = log;
  write_file_atomic(dir + "/metrics.json", all.dump(2) + "\n");
}

}  // namespace

int run_training(const TrainArgs& a) {
  if (a.threads > 0) ThreadPool::set_global_threads(a.threads);
  DatasetOptions dopts;
  dopts.downscale = a.downscale;
  dopts.skip_missing_images = a.skip_missing;
  auto t_load = std::chrono::steady_clock::now();
  auto data = std::make_shared<Dataset>(load_dataset(a.data, dopts));
  log_info(strprintf("loaded %s: %zu train, %zu test views of %dx%d in %.1f s", a.data.c_str(), data->train.size(),
                     data->test.size(), data->train[0].width(), data->train[0].height(),
                     std::chrono::duration<double>(std::chrono::steady_clock::now() - t_load).count()));
  const std::vector<View>& test_views = data->test.empty() ? data->val : data->test;

  std::unique_ptr<Trainer> trainer;
  if (!a.resume.empty()) {
    trainer = std::make_unique<Trainer>(data, load_snapshot(a.resume));
  } else {
    TrainerOptions o = trainer_options(a);
    // The learning-rate schedule decays over the run's budget (a resumed run keeps its own).
    o.budget_steps = a.steps;
    o.budget_seconds = a.seconds > 0 ? a.seconds : (a.steps > 0 ? 0 : 60.0);
    trainer = std::make_unique<Trainer>(data, o);
  }
  std::error_code ec;
  std::filesystem::create_directories(a.out, ec);
  if (ec) throw_error(a.out, "--out", "cannot create directory: " + ec.message());
  // What this run uses and what it leaves out, printed and kept beside the snapshot.
  const ResolvedConfig resolved = resolve_training_config(*trainer);
  for (const std::string& l : resolved.lines) log_info("config: " + l);
  nlohmann::json config_file = resolved.json;
  config_file["trainer"] = trainer->options().to_json();
  write_file_atomic(a.out + "/config.json", config_file.dump(2) + "\n");

  const std::string snap_path = a.out + "/snapshot.pleno";
  auto last_save = std::chrono::steady_clock::now();
  const bool tty = ::isatty(STDERR_FILENO);
  const double budget = a.seconds > 0 ? a.seconds : (a.steps > 0 ? 0 : 60.0);
  std::vector<LogRow> rows;
  double train_seconds = 0, last_print = -1, last_eval = 0;
  int64_t samples_since = 0;
  double seconds_since = 0;
  auto done = [&] {
    if (a.steps > 0 && trainer->steps() >= a.steps) return true;
    return budget > 0 && train_seconds >= budget;
  };
  while (!done()) {
    StepStats s = trainer->step();
    train_seconds += s.seconds;
    samples_since += s.samples;
    seconds_since += s.seconds;
    const bool eval_now = a.eval_every > 0 && train_seconds - last_eval >= a.eval_every;
    if (train_seconds - last_print >= 1.0 || eval_now || done()) {
      LogRow row{train_seconds, s.step, s.loss, s.psnr, NAN, NAN, samples_since / std::max(1e-9, seconds_since),
                 trainer->mean_samples_per_ray()};
      samples_since = 0;
      seconds_since = 0;
      if (eval_now && !test_views.empty()) {
        EvalOptions eo;
        eo.max_views = a.eval_views;
        EvalResult er = evaluate(trainer->model(), *data, test_views, eo);
        row.test_psnr = er.mean_psnr;
        row.test_ssim = er.mean_ssim;
        last_eval = train_seconds;
      }
      rows.push_back(row);
      const double frac = a.steps > 0 ? double(s.step) / a.steps : train_seconds / budget;
      const double eta = frac > 0 ? train_seconds * (1 - frac) / frac : NAN;
      std::string line = strprintf("step %6lld  %5.2f M samples/s  loss %.5f  train PSNR %5.2f dB", (long long)s.step,
                                   row.samples_per_second / 1e6, s.loss, s.psnr);
      if (!std::isnan(row.test_psnr)) line += strprintf("  test PSNR %5.2f dB", row.test_psnr);
      line += "  elapsed " + format_duration(train_seconds) + "  ETA " + format_duration(eta);
      std::fprintf(stderr, tty ? "\r%s\x1b[K" : "%s\n", line.c_str());
      last_print = train_seconds;
    }
    // Periodic snapshots (atomic: a crash or kill during a save leaves the previous one).
    if (a.save_every > 0 && !done() &&
        std::chrono::duration<double>(std::chrono::steady_clock::now() - last_save).count() >= a.save_every) {
      save_snapshot(snap_path, trainer->snapshot());
      last_save = std::chrono::steady_clock::now();
    }
  }
  if (tty) std::fprintf(stderr, "\n");

  save_snapshot(snap_path, trainer->snapshot());
  EvalOptions eo;
  eo.image_dir = a.out + "/renders";
  eo.max_views = a.final_views;
  eo.progress = eval_progress("final evaluation");
  EvalResult er = evaluate(trainer->model(), *data, test_views, eo);
  nlohmann::json summary = {{"dataset", a.data},
                            {"model", a.model},
                            {"steps", trainer->steps()},
                            {"skipped_steps", trainer->skipped_steps()},
                            {"train_seconds", train_seconds},
                            {"test_psnr", er.mean_psnr},
                            {"test_ssim", er.mean_ssim},
                            {"test_views", er.views.size()},
                            {"samples_per_ray", er.mean_samples_per_ray},
                            {"render_seconds_per_view", er.mean_render_seconds},
                            {"occupied_fraction", trainer->model().grid().occupied_fraction()}};
  if (!rows.empty()) rows.back().test_psnr = er.mean_psnr, rows.back().test_ssim = er.mean_ssim;
  write_metrics(a.out, rows, summary);
  std::printf("trained %lld steps in %.1f s; test PSNR %.2f dB, SSIM %.4f over %zu views\n",
              (long long)trainer->steps(), train_seconds, er.mean_psnr, er.mean_ssim, er.views.size());
  std::printf("wrote %s, %s/metrics.csv, %s/metrics.json and %s/renders/\n", snap_path.c_str(), a.out.c_str(),
              a.out.c_str(), a.out.c_str());
  if (a.json) std::printf("%s\n", summary.dump().c_str());
  return 0;
}

Action add_train_command(CLI::App& root) {
  auto args = std::make_shared<TrainArgs>();
  CLI::App* sub = root.add_subcommand("train", "Train a radiance field on a dataset");
  sub->add_option("DATA", args->data, "Dataset folder or builtin:default")->required();
  sub->add_option("--model", args->model, "Model (ngp: hash grid, the default; nerf: the original MLP)")->check(CLI::IsMember(field_models()));
  auto* secs = sub->add_option("--seconds", args->seconds, "Training wall-clock budget (default 60)")->check(CLI::PositiveNumber);
  sub->add_option("--steps", args->steps, "Step budget instead of seconds")->check(CLI::PositiveNumber)->excludes(secs);
  sub->add_option("--out", args->out, "Output folder")->capture_default_str();
  sub->add_option("--eval-every", args->eval_every, "Seconds of training between test evaluations (0: only at the end)");
  sub->add_option("--eval-views", args->eval_views, "Test views per intermediate evaluation")->capture_default_str();
  sub->add_option("--final-views", args->final_views,
                  "Test views of the final evaluation and renders (0: all; lego's 200 views take minutes on the CPU)")
      ->capture_default_str()
      ->check(CLI::Range(0, 1 << 20));
  sub->add_option("--batch", args->batch, "Target samples per step")->capture_default_str()->check(CLI::Range(1024, 1 << 22));
  sub->add_option("--lr", args->lr, "Adam learning rate (default: the model's, 1e-2 ngp, 2e-3 nerf)")
      ->check(CLI::NonNegativeNumber);
  sub->add_option("--seed", args->seed, "Random seed")->capture_default_str();
  sub->add_option("--scene", args->scene,
                  "Scene kind: auto (decided from the views), object (the scene box), unbounded (contracted 360-degree "
                  "capture), forward (contracted, cameras facing one way)")
      ->check(CLI::IsMember(scene_kinds()))
      ->capture_default_str();
  sub->add_option("--appearance", args->appearance,
                  "Per-image appearance embedding: -1 auto (off for now, with the reason in the resolved config), 0 off, D numbers per "
                  "training image (ngp)")
      ->check(CLI::Range(-1, 256))
      ->capture_default_str();
  sub->add_option("--threads", args->threads, "Worker threads (0: all cores)")->capture_default_str();
  sub->add_option("--downscale", args->downscale, "Downscale images by this factor")->check(CLI::Range(1, 64));
  sub->add_option("--resume", args->resume, "Resume from a snapshot");
  sub->add_flag("--json", args->json, "Last stdout line: a JSON summary");
  sub->add_flag("--skip-missing", args->skip_missing,
                "Skip frames whose image file does not exist (instant-ngp / nerfstudio; default: an error)");
  sub->add_option("--save-every", args->save_every,
                  "Also save OUT/snapshot.pleno every this many wall-clock seconds while training (0: only at the end)")
      ->check(CLI::NonNegativeNumber);
  return [args] { return run_training(*args); };
}

}  // namespace pleno::app
