#include <cstdio>
#include <memory>

#include "app/commands.h"
#include "app/progress.h"
#include "core/data/dataset_io.h"
#include "core/util/error.h"
#include "core/nerf/evaluate.h"
#include "core/nerf/snapshot.h"
#include "core/nerf/trainer.h"
#ifdef PLENO_HAVE_UI
#include "ui/baked_eval.h"
#endif

namespace pleno::app {

namespace {
bool is_glb(const std::string& path) {
  return path.size() >= 4 && (path.compare(path.size() - 4, 4, ".glb") == 0 || path.compare(path.size() - 4, 4, ".GLB") == 0);
}

struct EvalArgs {
  std::string snapshot, data, split = "test", out;
  int max_views = 0;
  int downscale = 1;
  bool json = false;
  bool skip_missing = false;
  int msaa = 0;
};

int run_eval(const EvalArgs& a) {
  // A baked scene (pleno bake) is rendered through the viewer's GL path, offscreen.
  const bool baked = is_glb(a.snapshot);
#ifndef PLENO_HAVE_UI
  if (baked) throw Error(error_text(a.snapshot, "", "evaluating a baked scene needs the viewer's GL code (PLENO_BUILD_UI=ON)"));
#endif
  std::unique_ptr<NerfModel> model;
  if (!baked && a.msaa > 0) throw UsageError("eval --msaa applies to baked scenes (.glb)");
  if (!baked) model = model_from_snapshot(load_snapshot(a.snapshot));
  DatasetOptions dopts;
  dopts.downscale = a.downscale;
  dopts.skip_missing_images = a.skip_missing;
  Dataset data = load_dataset(a.data, dopts);
  const std::vector<View>& views = a.split == "train" ? data.train : a.split == "val" ? data.val : data.test;
  if (views.empty()) throw Error(error_text(a.data, a.split, "the dataset has no views in this split"));
  EvalOptions eo;
  eo.max_views = a.max_views;
  eo.image_dir = a.out;
  eo.progress = eval_progress("evaluating");
  EvalResult r;
#ifdef PLENO_HAVE_UI
  if (baked) r = ui::evaluate_baked(a.snapshot, data, views, eo, a.msaa);
#endif
  if (!baked) r = evaluate(*model, data, views, eo);
  for (const auto& v : r.views) std::printf("%-28s PSNR %6.2f dB  SSIM %.4f  %.2f s\n", v.name.c_str(), v.psnr, v.ssim, v.render_seconds);
  std::printf("mean over %zu %s views: PSNR %.2f dB, SSIM %.4f, %.2f s per view, %.1f samples per ray\n", r.views.size(),
              a.split.c_str(), r.mean_psnr, r.mean_ssim, r.mean_render_seconds, r.mean_samples_per_ray);
  if (!a.out.empty()) std::printf("wrote renders and error images to %s\n", a.out.c_str());
  if (a.json) {
    nlohmann::json j = {{"psnr", r.mean_psnr}, {"ssim", r.mean_ssim}, {"views", r.views.size()}};
    std::printf("%s\n", j.dump().c_str());
  }
  return 0;
}
}  // namespace

Action add_eval_command(CLI::App& root) {
  auto a = std::make_shared<EvalArgs>();
  CLI::App* sub = root.add_subcommand("eval", "Evaluate a snapshot: PSNR/SSIM per view and mean, renders and error images");
  sub->add_option("SNAPSHOT", a->snapshot,
                  "Snapshot file (.pleno), or a baked scene (.glb, pleno bake: rendered with OpenGL offscreen; needs a "
                  "display or xvfb-run)")
      ->required();
  sub->add_option("DATA", a->data, "Dataset folder or builtin:default")->required();
  sub->add_option("--split", a->split, "Split to evaluate")->check(CLI::IsMember({"test", "val", "train"}))->capture_default_str();
  sub->add_option("--out", a->out, "Folder for renders and error images");
  sub->add_option("--max-views", a->max_views, "Evaluate at most this many views, spread evenly over the split (0: all)");
  sub->add_option("--downscale", a->downscale, "Downscale images by this factor")->check(CLI::Range(1, 64));
  sub->add_flag("--json", a->json, "Last stdout line: {\"psnr\", \"ssim\", \"views\"}");
  sub->add_option("--msaa", a->msaa, "Baked scenes: multisampled render with this many samples a pixel (0: none)")
      ->capture_default_str()
      ->check(CLI::Range(0, 16));
  sub->add_flag("--skip-missing", a->skip_missing,
                "Skip frames whose image file does not exist (instant-ngp / nerfstudio; default: an error)");
  return [a] { return run_eval(*a); };
}

}  // namespace pleno::app
