// The viewer's script verbs (ui/script_verbs.h): settings, the session, the camera, screenshots,
// expectations and benchmarks. Each entry: name, arguments, help, implementation.
#include "ui/script_verbs.h"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <mutex>

#include "core/image/image_io.h"
#include "core/image/video_writer.h"
#include "core/nerf/evaluate.h"
#include "core/util/file_util.h"
#include "core/util/log.h"
#include "ui/display_path.h"
#include "ui/viewer_impl.h"

namespace pleno::ui {

namespace {

using Result = ScriptHost::Result;

// Mean absolute difference of two images in [0, 1] (sizes must agree), and per-image spread.
double image_difference(const ImageF& a, const ImageF& b) {
  if (a.width != b.width || a.height != b.height || a.channels != b.channels || a.empty()) return -1;
  double s = 0;
  for (size_t i = 0; i < a.data.size(); ++i) s += std::abs(a.data[i] - b.data[i]);
  return s / double(a.data.size());
}
double image_spread(const ImageF& a) {
  if (a.empty()) return 0;
  double mean = 0, sq = 0;
  for (float v : a.data) mean += v;
  mean /= double(a.data.size());
  for (float v : a.data) sq += (v - mean) * (v - mean);
  return std::sqrt(sq / double(a.data.size()));
}

// Frames and size of a video, counted by ffprobe (-1 where it says nothing).
struct VideoProbe {
  int frames = -1, width = -1, height = -1;
};
VideoProbe probe_video(const std::string& ffprobe, const std::string& path) {
  std::string quoted = "'";
  for (char c : path) quoted += c == '\'' ? std::string("'\\''") : std::string(1, c);
  quoted += "'";
  const std::string cmd = ffprobe +
                          " -v error -select_streams v:0 -count_frames -show_entries "
                          "stream=width,height,nb_read_frames -of default=noprint_wrappers=1 " +
                          quoted;
  std::string text;
  if (FILE* p = popen(cmd.c_str(), "r")) {
    char buf[256];
    while (std::fgets(buf, sizeof(buf), p)) text += buf;
    pclose(p);
  }
  auto field = [&](const std::string& key) {
    const size_t at = text.find(key + "=");
    return at == std::string::npos ? -1 : std::atoi(text.c_str() + at + key.size() + 1);
  };
  return {field("nb_read_frames"), field("width"), field("height")};
}

// "the error 'E' does not mention 'T'" unless T is empty or in E.
std::string mention_error(const std::string& error, const std::string& text) {
  if (text.empty() || error.find(text) != std::string::npos) return "";
  return "the error '" + error + "' does not mention '" + text + "'";
}

}  // namespace

std::span<const ScriptVerb<Viewer>> Viewer::script_verbs() {
  static const ScriptVerb<Viewer> kVerbs[] = {
      {"watchdog", "SECONDS", "fails the script only after this long (default 900)",
       [](Viewer& v, const ScriptAction& a, int) -> Result {
         if (!(a.num(0, 0) > 0)) return {true, "watchdog needs a positive number of seconds"};
         v.m_script_watchdog = a.num(0, 0);
         return {};
       }},
      {"quit", "", "ends the session (exit code 1 when an expectation failed)",
       [](Viewer& v, const ScriptAction&, int) -> Result {
         v.m_quit = true;
         return {};
       }},
      {"mode", "MODE", "the render mode (rgb, depth, opacity, normals, samples, error, occupancy, baked)",
       [](Viewer& v, const ScriptAction& a, int) -> Result {
         const auto m = render_mode_from_key(a.arg(0));
         if (!m) return {true, "unknown render mode '" + a.arg(0) + "'"};
         v.m_view.mode = *m;
         return {};
       }},
      {"bake", "[TRIANGLES TEXTURE DEGREE FILE]",
       "bakes the current model for fly-through as the Bake panel does (50000 2048 1 runs/baked.glb)",
       [](Viewer& v, const ScriptAction& a, int frame) -> Result {
         // A snapshot being loaded publishes its model a few frames later: wait up to 60 s.
         if (frame == 0) v.m_bake_wait_start = v.now_seconds();
         if (!v.m_model) {
           if (v.now_seconds() - v.m_bake_wait_start > 60) return {true, "no model to bake"};
           return {false, ""};
         }
         v.m_bake_panel.triangles = int(a.num(0, v.m_bake_panel.triangles));
         v.m_bake_panel.texture_size = int(a.num(1, v.m_bake_panel.texture_size));
         v.m_bake_panel.degree = int(a.num(2, v.m_bake_panel.degree));
         if (!a.arg(3).empty()) v.m_bake_panel.out_path = v.resolve(a.arg(3));
         v.start_bake();
         return {};
       }},
      {"bake_cancel", "", "cancels the running bake",
       [](Viewer& v, const ScriptAction&, int) -> Result {
         v.m_bake.cancel();
         return {};
       }},
      {"wait_bake", "[T]", "until the bake has ended (fails after T seconds, default 300)",
       [](Viewer& v, const ScriptAction& a, int frame) -> Result {
         if (frame == 0) v.m_bake_wait_start = v.now_seconds();
         if (!v.m_bake.running() && frame > 0) return {};
         if (v.now_seconds() - v.m_bake_wait_start > a.num(0, 300)) return {true, "the bake is still running"};
         return {false, ""};
       }},
      {"expect_bake", "ok|cancelled|error [TEXT]", "how the last bake ended (an error mentioning TEXT)",
       [](Viewer& v, const ScriptAction& a, int) -> Result {
         const auto st = v.m_bake.status();
         std::printf("pleno view: script: bake %s: %s, %lld triangles, %.1f s\n", st->out_path.c_str(), st->stage.c_str(),
                     (long long)st->stats.triangles, st->elapsed);
         if (st->serial == 0 || st->running) return {true, "no finished bake"};
         const std::string want = a.arg(0);
         if (want == "error") {
           if (st->error.empty()) return {true, "the bake did not fail"};
           const std::string m = mention_error(st->error, a.arg(1));
           if (!m.empty()) return {true, m};
           return {};
         }
         if (!st->error.empty()) return {true, "the bake failed: " + st->error};
         if (want == "cancelled" && !st->cancelled) return {true, "the bake was not cancelled"};
         if (want == "ok" && (st->cancelled || !st->scene)) return {true, "the bake did not finish"};
         if (want == "ok" && !(v.m_baked && v.m_baked->ready())) return {true, "the baked scene is not drawable"};
         return {};
       }},
      {"drop", "PATH", "PATH dropped on the window (photos or a video import; a dataset or snapshot loads)",
       [](Viewer& v, const ScriptAction& a, int) -> Result {
         v.m_dropped.push_back(a.arg(0));
         return {};
       }},
      {"wait_import", "[T]", "until the import has ended (fails after T seconds, default 600)",
       [](Viewer& v, const ScriptAction& a, int frame) -> Result {
         if (frame == 0) v.m_import_wait_start = v.now_seconds();
         const auto st = v.m_import.status();
         // Ended, and the viewer has taken the outcome (loaded the dataset) on a frame since.
         if (frame > 1 && st->finished && !st->running && v.m_import_seen == st->serial) return {};
         if (v.now_seconds() - v.m_import_wait_start > a.num(0, 600)) return {true, "the import is still running"};
         return {false, ""};
       }},
      {"wait_import_cameras", "N [T]", "until a running import shows N cameras (fails after T seconds, default 600)",
       [](Viewer& v, const ScriptAction& a, int frame) -> Result {
         if (frame == 0) v.m_import_wait_start = v.now_seconds();
         const auto st = v.m_import.status();
         if (st->running && st->scene && st->scene->cameras.size() >= size_t(a.num(0, 1))) return {};
         if (st->finished && !st->running && frame > 1) return {true, "the import ended first"};
         if (v.now_seconds() - v.m_import_wait_start > a.num(1, 600)) return {true, "no such model yet"};
         return {false, ""};
       }},
      {"expect_import", "ok N|error [TEXT]",
       "how the last import ended: N cameras registered, shown live while it ran, the view framed on them, "
       "and the dataset loaded (or an error mentioning TEXT)",
       [](Viewer& v, const ScriptAction& a, int) -> Result {
         const auto st = v.m_import.status();
         std::printf("pleno view: script: import %s -> %s: %zu/%zu registered, %zu points, %zu cameras shown live%s%s\n",
                     st->input.c_str(), st->out_dir.c_str(), st->registered, st->images, st->points,
                     v.m_import_live_serial == st->serial ? v.m_import_live_cameras : size_t(0),
                     st->error.empty() ? "" : ", error: ", st->error.c_str());
         if (st->serial == 0 || !st->finished) return {true, "no finished import"};
         if (a.arg(0) == "error") {
           if (st->error.empty()) return {true, "the import did not fail"};
           const std::string m = mention_error(st->error, a.arg(1));
           if (!m.empty()) return {true, m};
           return {};
         }
         if (!st->error.empty()) return {true, "the import failed: " + st->error};
         if (st->cancelled) return {true, "the import was cancelled"};
         const size_t want = size_t(a.num(1, 0));
         if (want > 0 && st->registered != want)
           return {true, strprintf("%zu cameras registered, expected %zu", st->registered, want)};
         if (v.m_import_live_serial != st->serial || v.m_import_live_cameras == 0)
           return {true, "no cameras were shown while the import ran"};
         if (v.m_import_framed != st->serial) return {true, "the view was not framed on the import"};
         if (v.m_train_panel.dataset_path != relative_to_working_dir(st->out_dir))
           return {true, "the imported dataset was not loaded (dataset: " + v.m_train_panel.dataset_path + ")"};
         return {};
       }},
      {"set", "KEY VALUE", "a setting (the keys below)",
       [](Viewer& v, const ScriptAction& a, int frame) -> Result {
         const auto* setting = find_script_verb(script_settings(), a.arg(0));
         if (!setting) return {true, "unknown setting '" + a.arg(0) + "'"};
         return setting->run(v, a, frame);
       }},
      {"snap", "train|test I", "the view snaps to dataset camera I of the split",
       [](Viewer& v, const ScriptAction& a, int) -> Result {
         v.snap(a.arg(0) == "test" ? 1 : 0, int(a.num(1, 0)));
         return {};
       }},
      {"camera", "EX EY EZ TX TY TZ", "the free camera at eye E looking at target T",
       [](Viewer& v, const ScriptAction& a, int) -> Result {
         v.m_camera.set_pose(Eigen::Vector3d(a.num(0, 0), a.num(1, -4), a.num(2, 2)),
                             Eigen::Vector3d(a.num(3, 0), a.num(4, 0), a.num(5, 0)));
         v.m_camera_moved = true;
         return {};
       }},
      {"reset_camera", "", "the camera goes back to the home view",
       [](Viewer& v, const ScriptAction&, int) -> Result {
         v.m_camera.reset();
         v.m_camera_moved = true;
         return {};
       }},
      {"screenshot", "FILE", "the window as a PNG (relative names: in the screenshot folder)",
       [](Viewer& v, const ScriptAction& a, int frame) { return v.script_capture(a, frame); }},
      {"screenshot_view", "FILE", "the rendered image's part of the window as a PNG",
       [](Viewer& v, const ScriptAction& a, int frame) { return v.script_capture(a, frame); }},
      {"save_render", "FILE", "the render thread's last frame (.png, or .exr with depth)",
       [](Viewer& v, const ScriptAction& a, int frame) { return v.script_capture(a, frame); }},
      {"load", "DATA", "loads a dataset (folder, transforms.json, builtin:default)",
       [](Viewer& v, const ScriptAction& a, int) -> Result {
         v.m_train_panel.dataset_path = a.arg(0);
         v.m_session.load_dataset(a.arg(0));
         return {};
       }},
      {"load_snapshot", "FILE [DATA]", "opens a .pleno snapshot (with its dataset, or DATA)",
       [](Viewer& v, const ScriptAction& a, int) -> Result {
         v.m_session.load_snapshot(v.resolve(a.arg(0)), a.arg(1));
         return {};
       }},
      {"save_snapshot", "FILE", "saves the model and training state",
       [](Viewer& v, const ScriptAction& a, int) -> Result {
         v.m_session.save_snapshot(v.resolve(a.arg(0)));
         return {};
       }},
      {"train", "on|off", "starts or pauses training",
       [](Viewer& v, const ScriptAction& a, int) -> Result {
         v.m_session.set_training(a.flag(0));
         return {};
       }},
      {"step", "", "one training step",
       [](Viewer& v, const ScriptAction&, int) -> Result {
         v.m_session.step_once();
         return {};
       }},
      {"reset", "", "training starts over from a fresh model",
       [](Viewer& v, const ScriptAction&, int) -> Result {
         v.m_session.reset();
         return {};
       }},
      {"expect_error", "[TEXT]", "the session shows an error (mentioning TEXT)",
       [](Viewer& v, const ScriptAction& a, int) -> Result {
         if (!v.m_state || v.m_state->error.empty()) return {true, "no error is shown"};
         if (std::string e = mention_error(v.m_state->error, a.arg(0)); !e.empty()) return {true, e};
         std::printf("pleno view: script: error shown as expected: %s\n", v.m_state->error.c_str());
         return {};
       }},
      {"expect_no_error", "", "the session shows no error",
       [](Viewer& v, const ScriptAction&, int) -> Result {
         if (v.m_state && !v.m_state->error.empty()) return {true, "unexpected error: " + v.m_state->error};
         return {};
       }},
      {"expect_training", "", "training is running and has taken a step",
       [](Viewer& v, const ScriptAction&, int) -> Result {
         if (!v.m_state || !v.m_state->training || v.m_state->step <= 0) return {true, "training is not running"};
         return {};
       }},
      {"expect_view_matches_render", "", "what GL shows is the render thread's last frame",
       [](Viewer& v, const ScriptAction&, int) -> Result {
         // What GL holds is the last frame taken from the render thread: uploads and shading are
         // partial (only the rows rendered since the previous one).
         if (!v.m_frame || v.m_frame->width <= 0) return {true, "no frame yet"};
         if (const std::string diff = v.m_gl->image.verify(*v.m_frame); !diff.empty()) return {true, diff};
         return {};
       }},
      {"expect_images_differ", "A B [D]", "images A and B differ by a mean absolute difference of D (0.002)",
       [](Viewer& v, const ScriptAction& a, int) -> Result {
         const ImageF x = read_image(v.resolve(a.arg(0))), y = read_image(v.resolve(a.arg(1)));
         const double d = image_difference(x, y), need = a.num(2, 0.002);
         std::printf("pleno view: script: %s vs %s: mean abs difference %.4f\n", a.arg(0).c_str(), a.arg(1).c_str(), d);
         if (d < need) return {true, "images differ by " + std::to_string(d) + " < " + std::to_string(need)};
         return {};
       }},
      {"expect_images_similar", "A B [D]", "images A and B differ by a mean absolute difference below D (0.002)",
       [](Viewer& v, const ScriptAction& a, int) -> Result {
         const ImageF x = read_image(v.resolve(a.arg(0))), y = read_image(v.resolve(a.arg(1)));
         const double d = image_difference(x, y), limit = a.num(2, 0.002);
         std::printf("pleno view: script: %s vs %s: mean abs difference %.4f\n", a.arg(0).c_str(), a.arg(1).c_str(), d);
         if (!(d < limit)) return {true, "images differ by " + std::to_string(d) + " >= " + std::to_string(limit)};
         return {};
       }},
      {"expect_nonempty", "FILE [S]", "the image is not nearly constant (spread at least S, 0.01)",
       [](Viewer& v, const ScriptAction& a, int) -> Result {
         const ImageF x = read_image(v.resolve(a.arg(0)));
         const double s = image_spread(x), need = a.num(1, 0.01);
         std::printf("pleno view: script: %s: spread %.4f\n", a.arg(0).c_str(), s);
         if (s < need) return {true, "image is nearly constant (spread " + std::to_string(s) + ")"};
         return {};
       }},
      {"expect_inspector", "", "the clicked ray has a profile with density and a radiance lobe",
       [](Viewer& v, const ScriptAction&, int) -> Result {
         const InspectState& in = v.m_inspect;
         if (!in.profile.valid) return {true, "no ray profile"};
         if (!in.lobe.valid) return {true, "no radiance lobe"};
         double sum = 0;
         for (float x : in.profile.sigma) sum += x;
         std::printf("pleno view: script: ray opacity %.3f depth %.3f, sum sigma %.1f\n", in.profile.opacity,
                     in.profile.expected_depth, sum);
         if (!(sum > 0)) return {true, "the ray profile has no density"};
         return {};
       }},
      {"expect_slice", "", "the density slice has been probed and is not empty",
       [](Viewer& v, const ScriptAction&, int) -> Result {
         if (!v.m_inspect.slice.valid) return {true, "no density slice"};
         if (!(v.m_inspect.slice.max_sigma > 0)) return {true, "the density slice is empty"};
         return {};
       }},
      {"expect_point_cloud", "N | error [TEXT]",
       "the dataset's point cloud has N points, or did not load with an error (mentioning TEXT)",
       [](Viewer& v, const ScriptAction& a, int) -> Result {
         if (a.arg(0) == "error") {
           if (v.m_points_error.empty()) return {true, "no point cloud error"};
           const std::string m = mention_error(v.m_points_error, a.arg(1));
           return {true, m};
         }
         const size_t want = size_t(a.num(0, -1));
         if (!v.m_points_error.empty()) return {true, "point cloud error: " + v.m_points_error};
         if (v.m_dataset_points.size() != want)
           return {true, strprintf("%zu points, expected %zu", v.m_dataset_points.size(), want)};
         return {};
       }},
      {"expect_file", "FILE", "the file exists",
       [](Viewer& v, const ScriptAction& a, int) -> Result {
         const std::string path = v.resolve(a.arg(0));
         if (!std::filesystem::exists(path)) return {true, "missing: " + path};
         return {};
       }},
      {"expect_no_file", "FILE", "the file does not exist",
       [](Viewer& v, const ScriptAction& a, int) -> Result {
         const std::string path = v.resolve(a.arg(0));
         if (std::filesystem::exists(path)) return {true, "exists: " + path};
         return {};
       }},
      {"expect_video", "FILE FRAMES [W H]", "the video has FRAMES frames (and is W x H), counted by ffprobe",
       [](Viewer& v, const ScriptAction& a, int) -> Result {
         const std::string path = v.resolve(a.arg(0));
         if (!std::filesystem::exists(path)) return {true, "missing: " + path};
         const std::string ffprobe = find_program("ffprobe");
         if (ffprobe.empty()) return {true, "ffprobe not found (apt-get install ffmpeg)"};
         const VideoProbe p = probe_video(ffprobe, path);
         std::printf("pleno view: script: %s: %d frames, %d x %d (ffprobe)\n", path.c_str(), p.frames, p.width,
                     p.height);
         if (p.frames != int(a.num(1, 0)))
           return {true, "the video has " + std::to_string(p.frames) + " frames, expected " + a.arg(1)};
         if (a.args.size() >= 4 && (p.width != int(a.num(2, 0)) || p.height != int(a.num(3, 0))))
           return {true, "the video is " + std::to_string(p.width) + " x " + std::to_string(p.height)};
         return {};
       }},
      {"click_view", "", "not supported: use click X Y",
       [](Viewer&, const ScriptAction&, int) -> Result { return {true, "use click X Y"}; }},
      {"report", "[FILE]", "UI frame times, render and training figures as JSON (printed, and to FILE)",
       [](Viewer& v, const ScriptAction& a, int) -> Result {
         const std::string json = v.report_json();
         std::printf("pleno view: report: %s", json.c_str());
         if (!a.arg(0).empty()) write_file_atomic(v.resolve(a.arg(0)), json);
         return {};
       }},
      {"reset_frame_stats", "", "the UI frame-time statistics start over",
       [](Viewer& v, const ScriptAction&, int) -> Result {
         v.m_frame_times = FrameStats();
         v.m_frame_work = FrameStats();
         return {};
       }},
      {"image_fit", "pe|none [L]", "opens the image-fitting window and fits the first training view",
       [](Viewer& v, const ScriptAction& a, int) -> Result {
         v.m_fit_panel.open = true;
         if (!v.m_fit) v.m_fit = std::make_unique<ImageFitRunner>();
         if (!v.m_dataset || v.m_dataset->train.empty()) return {true, "no dataset view to fit"};
         ImageFitConfig c;
         c.encoding = a.arg(0) == "none" ? FitEncoding::kNone : FitEncoding::kFrequency;
         c.pe_octaves = int(a.num(1, 6));
         v.m_fit_panel.positional_encoding = c.encoding != FitEncoding::kNone;
         v.m_fit_panel.octaves = c.pe_octaves;
         v.m_fit->start(ground_truth_rgb(v.m_dataset->train[0], v.m_dataset->background), c,
                        c.encoding == FitEncoding::kNone ? std::string("no PE") : "PE L=" + std::to_string(c.pe_octaves));
         return {};
       }},
      {"expect_image_fit", "MIN_PSNR", "the image fit reached MIN_PSNR dB (10) without an error",
       [](Viewer& v, const ScriptAction& a, int) -> Result {
         if (!v.m_fit) return {true, "no image fit"};
         const auto snap = v.m_fit->snapshot();
         std::printf("pleno view: script: image fit %s: iteration %lld, PSNR %.2f dB\n", snap->label.c_str(),
                     (long long)snap->iteration, snap->psnr);
         if (!snap->error.empty()) return {true, snap->error};
         if (!(snap->psnr >= a.num(0, 10))) return {true, "PSNR " + std::to_string(snap->psnr) + " below the bound"};
         return {};
       }},
      {"bench_render", "SIZE N", "N full frames of SIZE x SIZE on the render thread, timed (256, 5)",
       [](Viewer& v, const ScriptAction& a, int frame) { return v.script_bench_render(a, frame); }},
  };
  return kVerbs;
}

std::span<const ScriptVerb<Viewer>> Viewer::script_settings() {
  // `set KEY VALUE`: a table like the verbs' (name, value, help, implementation); the value is
  // argument 1.
  static const ScriptVerb<Viewer> kSettings[] = {
      {"mode", "MODE", "as the mode verb",
       [](Viewer& v, const ScriptAction& a, int) -> Result {
         const auto m = render_mode_from_key(a.arg(1));
         if (!m) return {true, "unknown render mode '" + a.arg(1) + "'"};
         v.m_view.mode = *m;
         return {};
       }},
      {"share", "F", "CPU share for training (1)",
       [](Viewer& v, const ScriptAction& a, int) -> Result {
         v.m_train_panel.share = float(a.num(1, 1));
         return {};
       }},
      {"resolution", "N", "long side of the full-resolution render, pixels (512)",
       [](Viewer& v, const ScriptAction& a, int) -> Result {
         v.m_view.max_resolution = int(a.num(1, 512));
         return {};
       }},
      {"fps", "F", "preview frames per second while the camera moves (12)",
       [](Viewer& v, const ScriptAction& a, int) -> Result {
         v.m_view.target_fps = float(a.num(1, 12));
         return {};
       }},
      {"truth", "off|blend|side", "the ground truth of a snapped view",
       [](Viewer& v, const ScriptAction& a, int) -> Result {
         v.m_view.truth = a.arg(1) == "blend"  ? TruthDisplay::kBlend
                          : a.arg(1) == "side" ? TruthDisplay::kSideBySide
                                               : TruthDisplay::kOff;
         return {};
       }},
      {"blend", "F", "ground-truth blend weight (0.5)",
       [](Viewer& v, const ScriptAction& a, int) -> Result {
         v.m_view.blend = float(a.num(1, 0.5));
         return {};
       }},
      {"fov", "DEG", "vertical field of view, degrees (40)",
       [](Viewer& v, const ScriptAction& a, int) -> Result {
         v.m_camera.set_fov(a.num(1, 40) * M_PI / 180.0);
         v.m_camera_moved = true;
         return {};
       }},
      {"fly", "on|off", "fly mode",
       [](Viewer& v, const ScriptAction& a, int) -> Result {
         v.m_camera.set_fly(a.flag(1));
         return {};
       }},
      {"slice", "on|off", "the density slice inspector",
       [](Viewer& v, const ScriptAction& a, int) -> Result {
         v.m_inspect.slice_on = a.flag(1);
         return {};
       }},
      {"slice_axis", "x|y|z", "the slice's normal axis",
       [](Viewer& v, const ScriptAction& a, int) -> Result {
         v.m_inspect.slice_axis = a.arg(1) == "x" ? 0 : a.arg(1) == "y" ? 1 : 2;
         return {};
       }},
      {"slice_pos", "F", "the slice's position along its axis, 0..1 of the box (0.5)",
       [](Viewer& v, const ScriptAction& a, int) -> Result {
         v.m_inspect.slice_offset = float(a.num(1, 0.5));
         return {};
       }},
      {"follow", "on|off", "the view shows each model training publishes",
       [](Viewer& v, const ScriptAction& a, int) -> Result {
         v.m_view.follow_training = a.flag(1);
         return {};
       }},
      {"cameras", "on|off", "dataset camera frustums in the scene",
       [](Viewer& v, const ScriptAction& a, int) -> Result {
         v.m_view.show_cameras = a.flag(1);
         return {};
       }},
      {"box", "on|off", "the scene box",
       [](Viewer& v, const ScriptAction& a, int) -> Result {
         v.m_view.show_box = a.flag(1);
         return {};
       }},
      {"points", "on|off", "the sparse point cloud (the dataset's PLY, an import's points)",
       [](Viewer& v, const ScriptAction& a, int) -> Result {
         v.m_view.show_points = a.flag(1);
         return {};
       }},
      {"curves", "on|off", "the large training-curves window",
       [](Viewer& v, const ScriptAction& a, int) -> Result {
         v.m_show_curves_window = a.flag(1);
         return {};
       }},
      {"x_steps", "on|off", "curves over steps instead of seconds",
       [](Viewer& v, const ScriptAction& a, int) -> Result {
         v.m_train_panel.x_axis_steps = a.flag(1);
         return {};
       }},
      {"lobe_scale", "F", "size of the radiance lobe drawn in the scene (1)",
       [](Viewer& v, const ScriptAction& a, int) -> Result {
         v.m_inspect.lobe_scale = float(a.num(1, 1));
         return {};
       }},
      {"eval", "SECONDS VIEWS", "test-set evaluation every SECONDS on VIEWS views (4 2)",
       [](Viewer& v, const ScriptAction& a, int) -> Result {
         v.m_session.set_eval(a.num(1, 4), int(a.num(2, 2)));
         return {};
       }},
      {"path_panel", "on|off", "the camera-path window",
       [](Viewer& v, const ScriptAction& a, int) -> Result {
         v.m_path_window = a.flag(1);
         return {};
       }},
  };
  return kSettings;
}

ScriptHost::Result Viewer::script_command(const ScriptAction& a, int frame) {
  if (const auto* verb = find_script_verb(script_verbs(), a.verb)) return verb->run(*this, a, frame);
  if (const auto* verb = find_script_verb(path_script_verbs(), a.verb)) return verb->run(*this, a, frame);
  return {true, "unknown action"};
}

ScriptHost::Result Viewer::script_capture(const ScriptAction& a, int frame) {
  const std::string path = resolve(a.arg(0));
  if (path.empty()) return {true, "expected a file name"};
  if (frame == 0) {
    if (a.verb == "screenshot") m_pending_window_shots.push_back({path, std::nullopt});
    else if (a.verb == "screenshot_view") m_pending_window_shots.push_back({path, m_image_rect});
    else save_render(path);
    return {false, ""};
  }
  if (!std::filesystem::exists(path)) return {true, "was not written: " + path};
  return {};
}

std::string Viewer::report_json() const {
  const RenderStats rs = m_worker.stats();
  char buf[1024];
  // Training figures too, for long runs (bench/long_run.sh): a NaN loss prints as nan, which
  // the harness treats as a failure.
  const SessionState empty;
  const SessionState& st = m_state ? *m_state : empty;
  std::snprintf(buf, sizeof(buf),
                "{\"ui_frame_ms_median\": %.3f, \"ui_frame_ms_p99\": %.3f, \"ui_work_ms_median\": %.3f, "
                "\"ui_work_ms_p99\": %.3f, \"frames\": %zu, \"preview_fps\": %.2f, \"pixels_per_second\": %.0f, "
                "\"refine_seconds\": %.3f, \"step\": %lld, \"skipped_steps\": %lld, \"train_seconds\": %.1f, "
                "\"loss\": %.6g, \"train_psnr\": %.3f, \"test_psnr\": %.3f, \"samples_per_second\": %.0f, "
                "\"samples_per_ray\": %.2f, \"error\": \"%s\"}\n",
                m_frame_times.median() * 1e3, m_frame_times.p99() * 1e3, m_frame_work.median() * 1e3,
                m_frame_work.p99() * 1e3, m_frame_times.count(), rs.preview_fps, rs.pixels_per_second,
                rs.last_refine_seconds, (long long)st.step, (long long)st.skipped_steps, st.train_seconds,
                st.last_loss, st.last_psnr, st.last_test_psnr, st.samples_per_second, st.samples_per_ray,
                st.error.empty() ? "" : "see log");
  return buf;
}

ScriptHost::Result Viewer::script_bench_render(const ScriptAction& a, int frame) {
  const int size = int(a.num(0, 256)), n = std::max(1, int(a.num(1, 5)));
  if (frame == 0) {
    if (!m_model) return {true, "no model to render"};
    {
      std::lock_guard<std::mutex> lock(m_mail->mutex);
      m_mail->bench_seconds.reset();
    }
    auto model = m_model;
    auto mail = m_mail;
    const Intrinsics intr = m_camera.intrinsics(size, size);
    const Pose pose = m_camera.pose();
    const Eigen::Vector3f bg = background();
    m_worker.post("bench", [model, mail, intr, pose, bg, n] {
      RenderOptions ro;
      ro.background = bg;
      ro.pixel_rays = 1;  // one ray a pixel, as a pass of the live view
      const double t0 = ui::now_seconds();
      double samples = 0;
      for (int i = 0; i < n; ++i) {
        const RenderedImage img = model->render(intr, pose, ro);
        for (float k : img.samples) samples += k;
      }
      const double per = (ui::now_seconds() - t0) / n;
      std::lock_guard<std::mutex> lock(mail->mutex);
      mail->bench_seconds = per;
      mail->bench_samples_per_ray = samples / (double(n) * intr.width * intr.height);
    });
    return {false, ""};
  }
  std::lock_guard<std::mutex> lock(m_mail->mutex);
  if (!m_mail->bench_seconds) return {false, ""};
  const double per = *m_mail->bench_seconds;
  std::printf("pleno view: bench_render %dx%d: %.1f ms per frame, %.2f fps, %.1f samples per ray (training %s, "
              "share %.2f)\n",
              size, size, per * 1e3, 1.0 / per, m_mail->bench_samples_per_ray,
              m_state && m_state->training ? "on" : "off", m_train_panel.share);
  return {};
}

// ---- help ----

namespace {

template <class Context>
void add_help(std::vector<ScriptVerbHelp>& out, std::string_view group, std::span<const ScriptVerb<Context>> table) {
  for (const ScriptVerb<Context>& v : table) out.push_back({group, v.name, v.synopsis, v.help});
}

}  // namespace

std::vector<ScriptVerbHelp> script_verb_help() {
  std::vector<ScriptVerbHelp> out;
  add_help(out, "runner", script_runner_verbs());
  add_help(out, "viewer", Viewer::script_verbs());
  add_help(out, "camera path", path_script_verbs());
  return out;
}

std::string script_help_text() {
  auto line = [](std::string_view name, std::string_view synopsis, std::string_view help, size_t width) {
    std::string head = "  " + std::string(name);
    if (!synopsis.empty()) head += " " + std::string(synopsis);
    if (head.size() + 2 > width) return head + "\n" + std::string(width, ' ') + std::string(help) + "\n";
    return head + std::string(width - head.size(), ' ') + std::string(help) + "\n";
  };
  constexpr size_t kWidth = 34;
  std::string out =
      "pleno view --script FILE: one action per line, a verb and its arguments ('#' starts a comment).\n"
      "A failed action is reported with the file and line and the script goes on; the viewer then exits 1.\n"
      "File names are relative to --screenshot-dir.\n";
  std::string_view group;
  for (const ScriptVerbHelp& h : script_verb_help()) {
    if (h.group != group) {
      group = h.group;
      out += "\n" + std::string(group) + ":\n";
    }
    out += line(h.name, h.synopsis, h.help, kWidth);
    if (h.name == "set")
      for (const ScriptVerb<Viewer>& s : Viewer::script_settings())
        out += line("  set " + std::string(s.name), s.synopsis, s.help, kWidth);
  }
  return out;
}

}  // namespace pleno::ui
