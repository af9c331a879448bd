// pleno import INPUT --out DATASET_DIR: photos or a video in, a transforms.json dataset out
// (COLMAP drives the poses; core/data/import_capture.h). --reference compares the imported poses
// with another transforms.json of the same images (core/camera/pose_alignment.h).
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>

#include "app/commands.h"
#include "app/progress.h"
#include "core/camera/pose_alignment.h"
#include "core/data/import_capture.h"
#include "core/util/error.h"
#include "core/util/log.h"

namespace pleno::app {

namespace {

struct ImportArgs {
  ImportOptions o;
  std::string matcher = "auto";
  std::string reference;
};

// Prints the stages on stderr: rewritten in place on a terminal, else a line per tenth of a stage.
std::function<void(const ImportProgress&)> import_progress() {
  const bool tty = ::isatty(STDERR_FILENO) != 0;
  auto last = std::make_shared<std::pair<int, int>>(0, -1);  // stage, tenth
  auto last_time = std::make_shared<double>(-1e9);
  return [tty, last, last_time](const ImportProgress& p) {
    std::string line = strprintf("[%d/%d] %s", p.stage, p.stage_count, p.name.c_str());
    if (p.fraction >= 0 && !p.finished) line += strprintf(" %3.0f%%", 100 * p.fraction);
    if (!p.detail.empty()) line += ": " + p.detail;
    if (p.finished)
      line += p.resumed ? " (resumed: finished by an earlier run)" : ", took " + format_duration(p.elapsed);
    else
      line += ", elapsed " + format_duration(p.elapsed) + (p.eta >= 0 ? ", ETA " + format_duration(p.eta) : "");
    if (tty) {
      std::fprintf(stderr, "\r%s\x1b[K%s", line.c_str(), p.finished ? "\n" : "");
    } else {
      const int tenth = p.fraction >= 0 ? int(10 * p.fraction) : -1;
      const bool new_stage = last->first != p.stage;
      if (!p.finished && !new_stage && (p.fraction >= 0 ? tenth <= last->second : p.elapsed - *last_time < 10)) return;
      *last = {p.stage, tenth};
      *last_time = p.elapsed;
      std::fprintf(stderr, "%s\n", line.c_str());
    }
    std::fflush(stderr);
  };
}

void compare_with_reference(const std::string& imported, const std::string& reference) {
  const TransformsComparison t = compare_transforms(imported, reference);
  const PoseComparison& c = t.poses;
  const std::vector<std::string>& names = t.names;
  std::printf("against %s: %zu common cameras (of %zu imported, %zu in the reference), similarity scale %.4g\n",
              reference.c_str(), names.size(), t.imported, t.reference, c.alignment.scale);
  std::printf("  rotation error: median %.3f deg, max %.3f deg\n", c.median_rotation_deg, c.max_rotation_deg);
  std::printf("  camera-centre error: median %.3f%%, max %.3f%% of the camera spread (RMS distance %.4g from the "
              "reference centroid)\n",
              100 * c.median_centre_rel, 100 * c.max_centre_rel, c.spread);
  size_t worst = 0;
  for (size_t i = 1; i < c.rotation_deg.size(); ++i)
    if (c.rotation_deg[i] > c.rotation_deg[worst]) worst = i;
  std::printf("  worst camera: %s (%.3f deg, %.3f%%)\n", names[worst].c_str(), c.rotation_deg[worst],
              100 * c.centre_rel[worst]);
}

}  // namespace

Action add_import_command(CLI::App& root) {
  CLI::App* sub = root.add_subcommand(
      "import", "Compute camera poses for your own photos or video with COLMAP and write a dataset "
                "(transforms.json, images/, sparse_points.ply) that `pleno train DATASET_DIR` trains on");
  auto args = std::make_shared<ImportArgs>();
  sub->add_option("INPUT", args->o.input, "A folder of photos (JPEG/PNG) or a video file (anything ffmpeg reads)")
      ->required();
  sub->add_option("--out", args->o.out_dir, "Dataset folder to write (re-running resumes after the last finished stage)")
      ->required();
  sub->add_option("--frames", args->o.frames, "Video: frames to keep, the sharpest of each equal window")
      ->check(CLI::Range(3, 100000))
      ->capture_default_str();
  sub->add_option("--matcher", args->matcher,
                  "auto (exhaustive up to 150 photos, sequential for video or more photos), exhaustive, sequential")
      ->check(CLI::IsMember({"auto", "exhaustive", "sequential"}))
      ->capture_default_str();
  sub->add_option("--downscale", args->o.downscale, "Write the images shrunk by this integer factor")
      ->check(CLI::Range(1, 64))
      ->capture_default_str();
  sub->add_option("--sift-max-size", args->o.sift_max_image_size,
                  "Longer image side SIFT features are extracted at (COLMAP's default is 3200)")
      ->check(CLI::Range(100, 16384))
      ->capture_default_str();
  sub->add_option("--sift-max-features", args->o.sift_max_features, "Features per image (COLMAP's default is 8192)")
      ->check(CLI::Range(100, 100000))
      ->capture_default_str();
  sub->add_option("--overlap", args->o.sequential_overlap, "Sequential matcher: neighbours matched per image")
      ->check(CLI::Range(1, 1000))
      ->capture_default_str();
  sub->add_option("--camera-model", args->o.camera_model,
                  "Lens model COLMAP estimates: OPENCV (phone photos), PINHOLE or SIMPLE_RADIAL for undistorted images, "
                  "RADIAL, SIMPLE_PINHOLE, OPENCV_FISHEYE")
      ->capture_default_str();
  sub->add_option("--threads", args->o.threads, "COLMAP threads (-1: all cores)")->capture_default_str();
  sub->add_option("--reference", args->reference,
                  "A transforms.json with poses of the same images: report rotation and camera-centre errors after a "
                  "similarity alignment");
  return [args] {
    ImportOptions o = args->o;
    parse_import_matcher(args->matcher, &o.matcher);
    o.progress = import_progress();
    const auto t0 = std::chrono::steady_clock::now();
    const ImportResult r = run_import(o);
    const double total = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const ImportedScene& s = r.scene;
    std::printf("imported %s -> %s: %zu of %zu images registered, %zu sparse points, matcher %s, aabb_scale %g\n",
                o.input.c_str(), r.transforms_path.c_str(), s.registered.size(), r.input_images, s.points.size(),
                import_matcher_name(r.matcher_used), s.aabb_scale);
    std::string times;
    for (size_t i = 0; i < r.stage_names.size(); ++i)
      times += strprintf("%s%s %s", i ? ", " : "", r.stage_names[i].c_str(),
                         r.stage_resumed[i] ? "resumed"
                                            : strprintf("%.1f s (CPU %.1f s)", r.stage_seconds[i],
                                                        r.stage_cpu_seconds[i]).c_str());
    double cpu = 0;
    for (double c : r.stage_cpu_seconds) cpu += c;
    std::printf("  stages: %s\n  total %.1f s wall, COLMAP CPU %.1f s\n", times.c_str(), total, cpu);
    if (!s.dropped.empty()) {
      std::string d;
      for (size_t i = 0; i < s.dropped.size(); ++i) d += (i ? ", " : "") + s.dropped[i];
      std::printf("  not registered (left out of transforms.json): %s\n", d.c_str());
    }
    std::printf("  COLMAP log: %s; train with: pleno train %s\n", r.log_path.c_str(), o.out_dir.c_str());
    if (!args->reference.empty()) compare_with_reference(r.transforms_path, args->reference);
    return 0;
  };
}

}  // namespace pleno::app
