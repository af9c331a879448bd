#pragma once
// The viewer's camera-path editor: keys taken from the current view, edited, reordered and
// retimed, paths generated (orbit, spiral, along the training cameras), loaded and saved
// (core/camera/camera_path.h does the spline and the files), a scrub slider and play that drive the
// main view, the path drawn in the scene, and the Render-video / Save-still settings. The panel
// is a plain function over PathEditorState; what needs the viewer (the camera, the session, the
// render thread) comes back as PathEditorActions.
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "core/camera/camera_path.h"
#include "core/data/dataset.h"
#include "ui/camera_controller.h"
#include "ui/overlay.h"
#include "ui/render_job_runner.h"
#include "ui/script_verbs.h"

namespace pleno::ui {

enum class PathGenerator { kOrbit, kSpiral, kTrainingCameras };

struct PathRenderSettings {
  std::string out = "renders/path.mp4";  // .mp4: a video; otherwise a folder of frames
  int width = 640, height = 480;
  float fps = 30;
  int spp = 1;
  bool modes[4] = {true, false, false, false};  // rgb, depth, opacity, normals (FrameMode order)
  int format = 0;                               // frame folders: 0 PNG, 1 EXR
  bool pause_training = true;                   // give both cores to the render while it runs
  std::string still_out = "renders/still.png";
};

struct PathEditorState {
  CameraPath path;           // keys in time order; loop_duration kept as span + loop_gap
  double loop_gap = 1.0;     // loop: seconds from the last key back round to the first
  int selected = -1;         // key index, -1 none
  int listed_selected = -1;  // the selection the key list last scrolled to
  double t = 0;              // scrub position, seconds from the path's start
  bool playing = false;
  bool preview = false;  // the main view shows the camera at t
  bool show_in_scene = true;
  float new_key_seconds = 1.0f;  // a key added after the last one comes this much later
  // Generators.
  int generator = 0;  // PathGenerator
  int generate_keys = 36;
  float generate_seconds = 6.0f;
  float orbit_elevation_deg = 25.0f;
  // Files.
  std::string file = "camera_path.json";
  int save_format = 0;  // CameraPathFormat
  PathRenderSettings render;
  std::string message;  // last outcome of an action (error or info)
  bool message_error = false;
  uint64_t version = 1;  // bumped by every edit of `path`
  double script_wait_start = 0;  // when the script's wait_render began (host clock)

  // Cached curve of `path` (rebuilt when version changes); null when the path cannot be evaluated.
  std::shared_ptr<const PathSpline> spline;
  uint64_t spline_version = 0;
  std::string spline_error;
  std::vector<Eigen::Vector3f> curve;  // the curve's polyline for the scene overlay, world space
  uint64_t curve_version = 0;
};

struct PathEditorActions {
  bool add_key = false;          // insert the current view after the selected key (or at the end)
  bool set_key_to_view = false;  // the selected key takes the current view
  bool delete_key = false;
  int move = 0;            // -1 earlier, +1 later (the selected key swaps places, times stay)
  bool go_to_key = false;  // the view jumps to the selected key
  bool generate = false;   // replace the path with state.generator's
  bool clear = false;
  bool load = false, save = false;
  bool scrubbed = false;  // t changed: preview the camera there
  std::optional<bool> play;
  bool render = false, cancel = false, still = false;
};

// Info the panel shows but does not own.
struct PathEditorInfo {
  const RenderJobStatus* job = nullptr;
  bool has_model = false;
  bool has_dataset = false;
};

void draw_path_editor_panel(PathEditorState& s, const PathEditorInfo& info, PathEditorActions& out);

// ---- edits (no ImGui; used by the panel's actions and the script) ----

// Marks `path` edited: keeps a loop's duration at span + loop_gap and drops the cached curve.
void path_changed(PathEditorState& s);
// The curve of the current path, rebuilt when edited; null (and spline_error set) when invalid.
const PathSpline* path_spline(PathEditorState& s);
// Inserts a key after `after` (-1 or the last: at the end, new_key_seconds after the last key;
// otherwise halfway between `after` and the next key). Returns its index.
int path_insert_key(PathEditorState& s, const Pose& c2w, double fov_y, int after);
void path_delete_key(PathEditorState& s, int index);
// Swaps key `index`'s camera (pose, fov) with its neighbour's; times stay. Returns the new index.
int path_move_key(PathEditorState& s, int index, int direction);
// Sets a key's time; throws pleno::Error unless it stays strictly between its neighbours (and,
// for a loop, within the loop).
void path_set_key_time(PathEditorState& s, int index, double time);
void path_set_loop(PathEditorState& s, bool loop);
// Replaces the path (generated or loaded), taking its loop gap from its duration.
void path_replace(PathEditorState& s, CameraPath path);

struct PathGenerateInputs {
  Eigen::Vector3d target{0, 0, 0};  // orbit centre: what the view looks at
  Eigen::Vector3d eye{0, -4, 2};    // orbit radius, elevation and start azimuth come from here
  Eigen::Vector3d up{0, 0, 1};
  double fov_y = 0.6911;
  const Dataset* dataset = nullptr;  // spiral and training-camera paths
};
// Throws pleno::Error (e.g. no dataset cameras for a spiral).
CameraPath generate_camera_path(PathGenerator kind, int keys, double seconds, double elevation_deg,
                                const PathGenerateInputs& in);

// The render job of the settings (frames from the path's duration and fps). Throws pleno::Error
// on bad modes.
RenderJob make_render_job(const PathEditorState& s, const Eigen::Vector3f& background);

// ---- actions (what the panel's buttons and the script ask for) ----

// What the path editor's actions need from the viewer: its camera, dataset, model and render
// jobs. The viewer implements it; tests/ui fakes it.
class PathEditorHost {
 public:
  virtual ~PathEditorHost() = default;
  virtual PathEditorState& path_editor() = 0;
  virtual const CameraController& camera() const = 0;
  // The main view shows this camera exactly, leaving a dataset view it was snapped to.
  virtual void show_camera(const Pose& c2w, const Intrinsics& intrinsics) = 0;
  virtual const Dataset* dataset() const = 0;
  virtual Eigen::Vector3f background() const = 0;
  // Render jobs (ui/render_job_runner.h): start_* return false when one is already running.
  virtual bool has_model() const = 0;
  virtual bool start_video(RenderJob job) = 0;
  virtual bool start_still(StillJob job) = 0;
  virtual void cancel_render() = 0;
  virtual std::shared_ptr<const RenderJobStatus> render_status() const = 0;
  // A render just started whose settings ask for both cores: pause training while it runs.
  virtual void pause_training_for_render() = 0;
  // Script file names: relative ones are taken from the screenshot folder.
  virtual std::string resolve(const std::string& path) const = 0;
  virtual double now_seconds() const = 0;
};

// Carries out the actions in order. A failed one leaves its error in state.message
// (message_error); the others report what they did there.
void apply_path_actions(PathEditorHost& host, const PathEditorActions& actions);
// The view shows the path's camera at t seconds from its start (clamped to the path).
void preview_path_at(PathEditorHost& host, double t);
// One UI frame of `dt` seconds: playback moves the preview on (looping or stopping at the end);
// a camera the user moved away from the path's ends the preview.
void advance_path_preview(PathEditorHost& host, double dt);

// The script's camera-path verbs (path_*, wait_render, expect_render, expect_path_keys, ...).
std::span<const ScriptVerb<PathEditorHost>> path_script_verbs();

// The path in the scene: the interpolated curve, a small frustum per key (the selected one
// highlighted), and the camera at the scrub position. `scale` sizes the frustums (world units).
void add_path_geometry(GeometryBatch& batch, PathEditorState& s, float scale);

}  // namespace pleno::ui
