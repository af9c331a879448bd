// pleno view [DATA|SNAPSHOT] and the default job of a bare `pleno`: the viewer training a
// dataset, or, without a display or a window, the headless training job instead.
#include <cstdio>
#include <cstdlib>
#include <string>

#include "app/commands.h"
#include "app/train_run.h"
#include "core/export/baked_scene.h"
#ifdef PLENO_HAVE_UI
#include "ui/script_verbs.h"
#include "ui/viewer.h"
#endif

namespace pleno::app {

namespace {

bool have_display() {
  const char* x = std::getenv("DISPLAY");
  const char* w = std::getenv("WAYLAND_DISPLAY");
  return (x && *x) || (w && *w);
}

// What the viewer would have done, without a window: train the data for a while and write the
// results to a folder.
int run_headless(const std::string& data, const std::string& why) {
  std::fprintf(stderr, "pleno: %s; running the headless equivalent instead: pleno train %s --seconds 60 --out runs/default\n",
               why.c_str(), data.c_str());
  TrainArgs args;
  args.data = data;
  args.seconds = 60;
  args.out = "runs/default";
  args.eval_every = 10;
  const int code = run_training(args);
  if (code == 0) std::fprintf(stderr, "pleno: wrote the rendered test views and metrics to %s/\n", args.out.c_str());
  return code;
}

struct ViewArgs {
  std::string data = "builtin:default";
  std::string script;
  int width = 1600, height = 1000;
  std::string screenshot_dir = "screenshots";
  bool no_train = false;
  std::string scene = "auto";
  bool script_help = false;
  double bench_seconds = 0;
  bool json = false;
};

bool is_glb(const std::string& path) {
  return path.size() >= 4 && (path.compare(path.size() - 4, 4, ".glb") == 0 || path.compare(path.size() - 4, 4, ".GLB") == 0);
}

int run_view(const ViewArgs& a) {
#ifdef PLENO_HAVE_UI
  if (a.script_help) {
    std::fputs(ui::script_help_text().c_str(), stdout);
    return 0;
  }
  const bool baked = is_glb(a.data);
  if (a.bench_seconds > 0 && !baked) throw UsageError("view --bench measures a baked scene: pass a .glb (pleno bake)");
  std::shared_ptr<const BakedScene> scene;
  if (baked) scene = std::make_shared<const BakedScene>(read_baked_glb(a.data));  // errors name the file
  if (!have_display()) {
    if (baked) {
      std::fprintf(stderr, "pleno view: a baked scene needs a display (run it under xvfb-run)\n");
      return 1;
    }
    if (!a.script.empty()) {
      std::fprintf(stderr, "pleno view: --script needs a display (run it under xvfb-run)\n");
      return 1;
    }
    return run_headless(a.data, "no display (DISPLAY and WAYLAND_DISPLAY are unset)");
  }
  ui::ViewerOptions o;
  o.data = a.data;
  o.script = a.script;
  o.width = a.width;
  o.height = a.height;
  o.screenshot_dir = a.screenshot_dir;
  o.train = !a.no_train;
  o.scene = a.scene;
  o.baked = scene;
  o.bench_seconds = a.bench_seconds;
  if (baked) o.data = "";
  try {
    return ui::run_viewer(o);
  } catch (const ui::ViewerUnavailable& e) {
    if (!a.script.empty() || baked) throw;
    return run_headless(a.data, std::string("the viewer cannot open a window (") + e.what() + ")");
  }
#else
  if (!a.script.empty() || a.script_help || is_glb(a.data)) {
    std::fprintf(stderr, "pleno view: this build has no viewer (PLENO_BUILD_UI=OFF)\n");
    return 1;
  }
  return run_headless(a.data, "this build has no viewer (PLENO_BUILD_UI=OFF)");
#endif
}

}  // namespace

int run_default_job() { return run_view(ViewArgs{}); }

Action add_view_command(CLI::App& root) {
  CLI::App* sub = root.add_subcommand("view", "Open the viewer: watch training live, fly through the scene, look inside it");
  auto args = std::make_shared<ViewArgs>();
  sub->add_option("data", args->data,
                  "Dataset (folder, transforms.json, builtin:default), a .pleno snapshot, or a baked scene (.glb from "
                  "pleno bake, or any glTF binary)")
      ->capture_default_str();
  sub->add_option("--script", args->script, "Replay a GUI script (verbs: --script-help) and exit when it ends");
  sub->add_flag("--script-help", args->script_help, "List the script verbs with their arguments, and exit");
  sub->add_option("--width", args->width, "Window width, pixels")->capture_default_str()->check(CLI::Range(320, 8192));
  sub->add_option("--height", args->height, "Window height, pixels")->capture_default_str()->check(CLI::Range(240, 8192));
  sub->add_option("--screenshot-dir", args->screenshot_dir, "Where screenshots (and script file names) go")
      ->capture_default_str();
  sub->add_flag("--no-train", args->no_train, "Load the dataset but do not start training");
  sub->add_option("--scene", args->scene, "Scene kind of a loaded dataset: auto, object, unbounded or forward (as pleno train)")
      ->check(CLI::IsMember(scene_kinds()))
      ->capture_default_str();
  CLI::Option* bench = sub->add_option("--bench", args->bench_seconds,
                  "Baked scenes: orbit for SECONDS with the view filling the window and print {\"fps\", "
                  "\"frame_ms_median\", \"frame_ms_p99\", \"width\", \"height\", \"triangles\"}")
      ->check(CLI::Range(0.5, 3600.0));
  // Without --bench there is no JSON to print (the viewer is interactive): a usage error, not a
  // window that silently ignores the flag.
  sub->add_flag("--json", args->json, "With --bench: the JSON line is the output (it always is; accepted for symmetry)")
      ->needs(bench);
  return [args] { return run_view(*args); };
}

}  // namespace pleno::app
