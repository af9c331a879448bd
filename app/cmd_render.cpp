// pleno render SNAPSHOT (--path PATH.json | --orbit N | --spiral N | --train-path N) --out OUT
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <memory>

#include "app/commands.h"
#include "app/progress.h"
#include "core/camera/camera_path_generators.h"
#include "core/camera/camera_path_io.h"
#include "core/data/dataset_io.h"
#include "core/util/error.h"
#include "core/util/log.h"
#include "core/export/render_frames.h"
#include "core/nerf/snapshot.h"
#include "core/nerf/trainer.h"

namespace pleno::app {

namespace {

constexpr double kPi = 3.14159265358979323846;

struct RenderArgs {
  std::string snapshot, path_file, out, format = "png", modes = "rgb", cameras;
  int orbit = 0, spiral = 0, train_path = 0;
  int width = 0, height = 0, frames = 0, spp = 1, crf = 18;
  double fps = 0, seconds = 0, fov = 40, radius = 0, elevation = 25;
  std::vector<double> centre, up{0, 0, 1}, background{1, 1, 1}, ngp_offset{0.5, 0.5, 0.5};
  double ngp_scale = 0.33, depth_scale = 1000;
  bool half = false, overwrite = false, keep_frames = false, quiet = false, ns_keyframes = false;
  bool constant_speed = false, loop = false;
  std::string camera_path_out, camera_path_format = "pleno";
};

// A progress bar on a terminal; a line every 10% otherwise (logs stay short).
class ProgressBar {
 public:
  explicit ProgressBar(bool quiet) : m_quiet(quiet), m_tty(::isatty(2) != 0) {}
  void update(const RenderProgress& p) {
    if (m_quiet) return;
    if (p.encoding) {
      finish_line();
      std::fprintf(stderr, "encoding %d frames with ffmpeg...\n", p.total);
      return;
    }
    const int rendered = p.done - p.skipped;
    const double eta = rendered > 0 ? p.seconds_per_frame * (p.total - p.done) : NAN;
    const std::string rate = rendered > 0 ? strprintf("%.2f s/frame", p.seconds_per_frame) : "skipping done frames";
    if (m_tty) {
      const int width = 30, filled = p.total > 0 ? int(double(width) * p.done / p.total) : width;
      std::string bar(size_t(filled), '=');
      if (filled < width) bar += '>' + std::string(size_t(width - filled - 1), ' ');
      std::fprintf(stderr, "\r[%s] %d/%d  %s  elapsed %s  ETA %s   ", bar.c_str(), p.done, p.total, rate.c_str(),
                   format_duration(p.seconds).c_str(), format_duration(eta).c_str());
      m_open = true;
      if (p.done == p.total) finish_line();
    } else {
      const int decile = p.total > 0 ? 10 * p.done / p.total : 10;
      if (decile > m_last_decile || p.done == p.total) {
        m_last_decile = decile;
        std::fprintf(stderr, "frame %d/%d  %s  elapsed %s  ETA %s\n", p.done, p.total, rate.c_str(),
                     format_duration(p.seconds).c_str(), format_duration(eta).c_str());
      }
    }
    std::fflush(stderr);
  }
  void finish_line() {
    if (m_open) std::fprintf(stderr, "\n");
    m_open = false;
  }

 private:
  bool m_quiet, m_tty, m_open = false;
  int m_last_decile = -1;
};

Eigen::Vector3d vec3(const std::vector<double>& v, const char* option) {
  if (v.size() != 3) throw UsageError(std::string(option) + " expects 3 numbers");
  return {v[0], v[1], v[2]};
}

// The occupied part of the scene box (from the occupancy grid), or the whole box when the grid is
// empty: where a generated path should look.
Eigen::AlignedBox3d occupied_box(const NerfModel& model) {
  const OccupancyGrid& g = model.grid();
  const int r = g.resolution();
  Eigen::AlignedBox3d box;
  const Eigen::Vector3d lo = model.aabb().min(), size = model.aabb().sizes();
  for (int z = 0; z < r; ++z)
    for (int y = 0; y < r; ++y)
      for (int x = 0; x < r; ++x)
        if (g.occupied_cell(x, y, z, 0)) {
          box.extend(lo + Eigen::Vector3d(double(x) / r, double(y) / r, double(z) / r).cwiseProduct(size));
          box.extend(lo + Eigen::Vector3d(double(x + 1) / r, double(y + 1) / r, double(z + 1) / r).cwiseProduct(size));
        }
  if (box.isEmpty()) return model.aabb();
  return box;
}

// Training cameras of a dataset: poses and vertical fields of view.
void dataset_cameras(const std::string& spec, std::vector<Pose>* poses, std::vector<double>* fovs) {
  log_info("loading " + spec + " for its training cameras");
  const Dataset data = load_dataset(spec);
  for (const View& v : data.train) {
    poses->push_back(v.c2w);
    fovs->push_back(2.0 * std::atan(0.5 * v.intrinsics.height / v.intrinsics.fy));
  }
}

// The path to render: the loaded one (with --constant-speed / --loop applied) or a generated one.
CameraPath make_path(const RenderArgs& a, const Snapshot& snap, const NerfModel& model, double fps, CameraPath p) {
  if (!a.path_file.empty()) {
    if (a.constant_speed) p.constant_speed = true;
    if (a.loop && !p.loop) {
      // Close the loop with one more mean key spacing.
      p.loop = true;
      const double span = p.keys.back().time - p.keys.front().time;
      p.loop_duration = p.keys.size() > 1 ? span * double(p.keys.size()) / double(p.keys.size() - 1) : 1.0;
    }
    return p;
  }
  const int frames = a.orbit > 0 ? a.orbit : a.spiral > 0 ? a.spiral : a.train_path;
  const double seconds = a.seconds > 0 ? a.seconds : frames / fps;
  const double fov = a.fov * kPi / 180.0;
  const Eigen::AlignedBox3d content = occupied_box(model);
  const Eigen::Vector3d centre = a.centre.empty() ? content.center() : vec3(a.centre, "--centre");
  if (a.orbit > 0) {
    OrbitOptions o;
    o.centre = centre;
    o.up = vec3(a.up, "--up");
    // Frame the occupied region's bounding sphere (5% margin) in the narrower field of view.
    const double aspect = double(a.width > 0 ? a.width : 512) / (a.height > 0 ? a.height : 512);
    const double narrow = aspect >= 1 ? fov : 2.0 * std::atan(std::tan(0.5 * fov) * aspect);
    const double sphere = 0.5 * content.sizes().norm();
    o.radius = a.radius > 0 ? a.radius : 1.05 * sphere / std::sin(0.5 * narrow);
    o.elevation_deg = a.elevation;
    o.keys = std::max(2, a.orbit);  // one key per frame: every frame lies exactly on the circle
    o.duration = seconds;
    o.fov_y = fov;
    log_info(strprintf("orbit: centre (%.3g, %.3g, %.3g), radius %.3g, elevation %.3g deg, %d frames over %.3g s",
                       centre.x(), centre.y(), centre.z(), o.radius, o.elevation_deg, a.orbit, seconds));
    return orbit_path(o);
  }
  const std::string spec = a.cameras.empty() ? recorded_dataset(snap.config, a.snapshot).spec : a.cameras;
  if (spec.empty())
    throw Error(a.snapshot +
                ": the snapshot does not name its dataset; pass --cameras DATASET for its training cameras");
  std::vector<Pose> poses;
  std::vector<double> fovs;
  dataset_cameras(spec, &poses, &fovs);
  if (a.spiral > 0) {
    SpiralOptions o;
    o.focus = centre;
    o.duration = seconds;
    o.fov_y = fovs.empty() ? fov : fovs[0];
    o.keys_per_rotation = std::max(2, a.spiral / o.rotations);
    return spiral_path(poses, o);
  }
  TrainPathOptions o;
  o.duration = seconds;
  o.fov_y = fov;
  return training_cameras_path(poses, fovs, o);
}

int run_render(const RenderArgs& a) {
  const int sources = int(!a.path_file.empty()) + int(a.orbit > 0) + int(a.spiral > 0) + int(a.train_path > 0);
  if (sources != 1) throw UsageError("render: give exactly one of --path FILE, --orbit N, --spiral N, --train-path N");
  // Check cheap settings before loading anything.
  RenderJob job;
  job.out = a.out;
  job.spp = a.spp;
  job.modes = parse_frame_modes(a.modes);
  job.format = a.format == "exr" ? FrameFileFormat::kExr : FrameFileFormat::kPng;
  job.half = a.half;
  job.background = vec3(a.background, "--background").cast<float>();
  job.depth_scale = a.depth_scale;
  job.overwrite = a.overwrite;
  job.keep_frames = a.keep_frames;
  job.video.crf = a.crf;
  if (is_video_path(a.out)) {
    for (FrameMode m : job.modes)
      if (m != FrameMode::kRgb)
        throw UsageError(std::string("render: a video holds the rgb mode only; render ") + frame_mode_name(m) +
                         " into a folder of frames (--out DIR --format png|exr)");
    if (find_program("ffmpeg").empty()) throw Error(a.out + ": ffmpeg not found: install it (apt-get install ffmpeg)");
  }
  CameraPath early_path;
  if (!a.path_file.empty()) {
    CameraPathIoOptions io;
    io.nerfstudio_keyframes = a.ns_keyframes;
    io.ngp.scale = a.ngp_scale;
    io.ngp.offset = vec3(a.ngp_offset, "--ngp-offset");
    early_path = load_camera_path(a.path_file, io);  // a bad path fails before the snapshot loads
  }

  const Snapshot snap = load_snapshot(a.snapshot);
  const std::unique_ptr<NerfModel> model = model_from_snapshot(snap);
  job.fps = a.fps > 0 ? a.fps : early_path.fps > 0 ? early_path.fps : 30.0;
  job.width = a.width > 0 ? a.width : early_path.width > 0 ? early_path.width : 512;
  job.height = a.height > 0 ? a.height : early_path.height > 0 ? early_path.height : 512;
  job.path = make_path(a, snap, *model, job.fps, early_path);
  const int generated = a.orbit > 0 ? a.orbit : a.spiral > 0 ? a.spiral : a.train_path;
  job.frames = a.frames > 0 ? a.frames : generated;
  // Written paths remember how they were rendered.
  job.path.width = job.width;
  job.path.height = job.height;
  job.path.fps = job.fps;
  if (!a.camera_path_out.empty()) {
    save_camera_path(a.camera_path_out, job.path, parse_camera_path_format(a.camera_path_format));
    std::printf("wrote the camera path to %s\n", a.camera_path_out.c_str());
  }
  const int total = job.frames > 0 ? job.frames : path_frame_count(job.path, job.fps);
  log_info(strprintf("rendering %d frames of %d x %d at %d spp (%s) to %s", total, job.width, job.height, job.spp,
                     a.modes.c_str(), a.out.c_str()));
  ProgressBar bar(a.quiet);
  const RenderResult r = run_render_job(*model, job, [&](const RenderProgress& p) { bar.update(p); });
  bar.finish_line();
  const double per_frame = r.rendered > 0 ? r.render_seconds / r.rendered : 0.0;
  if (is_video_path(a.out)) {
    std::printf("wrote %s: %d frames, %d x %d at %g fps (rendered %d, resumed %d) in %.1f s, %.3f s per frame render\n",
                r.output.c_str(), r.total, job.width + (job.width & 1), job.height + (job.height & 1), job.fps,
                r.rendered, r.skipped, r.seconds, per_frame);
  } else {
    std::printf("wrote %d frames to %s (rendered %d, resumed %d) in %.1f s, %.3f s per frame render\n", r.total,
                r.output.c_str(), r.rendered, r.skipped, r.seconds, per_frame);
  }
  return 0;
}

}  // namespace

Action add_render_command(CLI::App& root) {
  auto a = std::make_shared<RenderArgs>();
  CLI::App* sub = root.add_subcommand(
      "render", "Render a snapshot along a camera path into frames (PNG/EXR) or an H.264 video (.mp4)");
  sub->add_option("SNAPSHOT", a->snapshot, "Snapshot file (.pleno)")->required();
  auto* path = sub->add_option("--path", a->path_file,
                               "Camera path JSON: Pleno's, nerfstudio camera_path.json or instant-ngp base_cam.json");
  auto* orbit = sub->add_option("--orbit", a->orbit, "Render N frames of a 360 degree orbit around the scene")
                    ->check(CLI::Range(2, 1000000));
  auto* spiral = sub->add_option("--spiral", a->spiral,
                                 "Render N frames of a forward-facing spiral around the mean training camera")
                     ->check(CLI::Range(2, 1000000));
  auto* train = sub->add_option("--train-path", a->train_path,
                                "Render N frames along the training cameras (nearest-neighbour chain)")
                    ->check(CLI::Range(2, 1000000));
  path->excludes(orbit)->excludes(spiral)->excludes(train);
  orbit->excludes(spiral)->excludes(train);
  spiral->excludes(train);
  sub->add_option("--out", a->out, "Output: a folder of frames, or a file ending in .mp4")->required();
  sub->add_option("--format", a->format, "Frame files")->check(CLI::IsMember({"png", "exr"}))->capture_default_str();
  sub->add_option("--modes", a->modes,
                  "Comma-separated: rgb, depth, opacity, normals (PNG: a file each; EXR: channels)")
      ->capture_default_str();
  sub->add_flag("--half", a->half, "EXR: half floats instead of 32-bit floats");
  sub->add_option("--width", a->width, "Image width (default: the path file's, else 512)")->check(CLI::Range(1, 16384));
  sub->add_option("--height", a->height, "Image height (default: the path file's, else 512)")
      ->check(CLI::Range(1, 16384));
  sub->add_option("--fps", a->fps, "Frames per second (default: the path file's, else 30)")
      ->check(CLI::Range(0.001, 1000.0));
  sub->add_option("--frames", a->frames, "Number of frames (default: from the path's duration and fps)")
      ->check(CLI::Range(1, 1000000));
  sub->add_option("--spp", a->spp, "Jittered sub-pixel samples per pixel, averaged")
      ->check(CLI::Range(1, 4096))
      ->capture_default_str();
  sub->add_option("--background", a->background, "Background colour r g b in [0, 1] (PNG and video)")->expected(3);
  sub->add_option("--depth-scale", a->depth_scale, "PNG depth: 16-bit value per world unit")->capture_default_str();
  sub->add_flag("--overwrite", a->overwrite,
                "Re-render every frame (default: resume, skipping frames already written)");
  sub->add_flag("--keep-frames", a->keep_frames, "Video: keep the frame cache folder OUT.frames after encoding");
  sub->add_option("--crf", a->crf, "Video: x264 quality (0 lossless .. 51 worst)")
      ->check(CLI::Range(0, 51))
      ->capture_default_str();
  sub->add_flag("--quiet", a->quiet, "No progress output");
  // Generated paths.
  sub->add_option("--seconds", a->seconds, "Generated paths: duration (default: frames / fps)");
  sub->add_option("--fov", a->fov, "Generated paths: vertical field of view, degrees")
      ->check(CLI::Range(1.0, 170.0))
      ->capture_default_str();
  sub->add_option("--radius", a->radius, "Orbit radius (default: frames the occupied part of the scene)");
  sub->add_option("--elevation", a->elevation, "Orbit elevation above the horizon, degrees")->capture_default_str();
  sub->add_option("--centre", a->centre, "Orbit/spiral centre x y z (default: centre of the occupied region)")
      ->expected(3);
  sub->add_option("--up", a->up, "World up x y z")->expected(3);
  sub->add_option("--cameras", a->cameras,
                  "Spiral/train path: dataset with the training cameras (default: the snapshot's)");
  // Loaded paths.
  sub->add_flag("--constant-speed", a->constant_speed, "Move at constant speed along the path (arc-length timing)");
  sub->add_flag("--loop", a->loop, "Close the path into a loop");
  sub->add_flag("--ns-keyframes", a->ns_keyframes, "nerfstudio files: use the keyframes, not the dense camera_path");
  sub->add_option("--ngp-scale", a->ngp_scale, "instant-ngp paths: the dataset's scale")->capture_default_str();
  sub->add_option("--ngp-offset", a->ngp_offset, "instant-ngp paths: the dataset's offset x y z")->expected(3);
  sub->add_option("--camera-path-out", a->camera_path_out, "Also write the camera path used to this JSON file");
  sub->add_option("--camera-path-format", a->camera_path_format, "Format of --camera-path-out")
      ->check(CLI::IsMember({"pleno", "nerfstudio", "instant-ngp"}))
      ->capture_default_str();
  return [a] { return run_render(*a); };
}

}  // namespace pleno::app
