#pragma once
// Everything the viewer's panels show and edit, as plain structs. Panels are functions of this
// state (no globals, no static locals); what they want done comes back as UiActions, which the
// viewer applies after drawing.
#include <Eigen/Core>
#include <cstdint>
#include <optional>
#include <string>
#include <utility>

#include "core/nerf/trainer.h"
#include "core/nerf/probes.h"

namespace pleno::ui {

// kBaked: the baked scene (pleno bake, the Bake panel) drawn with GL at the window's resolution.
enum class RenderMode { kRgb, kDepth, kOpacity, kNormals, kSamples, kError, kOccupancy, kBaked };
inline constexpr int kRenderModeCount = 8;
const char* render_mode_label(RenderMode m);
const char* render_mode_key(RenderMode m);  // script / CLI name: rgb, depth, opacity, ...
std::optional<RenderMode> render_mode_from_key(const std::string& key);

enum class TruthDisplay { kOff, kSideBySide, kBlend };

struct ViewSettings {
  RenderMode mode = RenderMode::kRgb;
  bool auto_depth_range = true;
  float depth_lo = 2, depth_hi = 6;  // world units
  float error_gain = 4;
  TruthDisplay truth = TruthDisplay::kSideBySide;
  float blend = 0.5f;
  int max_resolution = 512;          // long side of the full-resolution render; 0 = window pixels
  float target_fps = 12;             // preview frame rate held while the camera moves
  int max_samples_per_ray = 256;     // cap for the view (training has its own)
  bool show_cameras = true, show_box = true;
  bool show_points = true;           // the sparse point cloud (the dataset's, or an import's)
  bool follow_training = true;       // render each model training publishes
};

struct SnapState {
  int split = 0;   // 0 train, 1 test
  int index = -1;  // -1: free camera
};

struct InspectState {
  bool has_ray = false;
  Eigen::Vector3f origin{0, 0, 0}, direction{0, 0, -1};
  Eigen::Vector2f pixel{0, 0};  // in the frame it was clicked on
  float render_depth = 0;       // expected depth the render found there
  RayProfile profile;
  RadianceLobe lobe;
  bool lobe_in_scene = true;
  float lobe_scale = 1.0f;
  uint64_t probed_model = 0;    // model version the probes show
  bool slice_on = false;
  int slice_axis = 2;
  float slice_offset = 0.5f;
  bool slice_log = true;
  DensitySlice slice;
  uint64_t sliced_model = 0;
};

struct TrainingPanelState {
  std::string dataset_path = "builtin:default";
  std::string snapshot_path = "runs/view.pleno";
  TrainerOptions options;      // being edited; applied with "Apply (resets)"
  bool options_loaded = false;
  float share = 0.75f;
  // Test-set PSNR costs full renders of test views (tens of seconds while the early model is
  // still fog): rarely, on one view, by default.
  float eval_seconds = 30.0f;
  int eval_views = 1;
  bool x_axis_steps = false;
};

struct UiActions {
  std::optional<std::string> load_dataset, load_snapshot, save_snapshot;
  std::optional<bool> set_training;
  bool step = false, reset = false;
  std::optional<TrainerOptions> apply_options;
  std::optional<std::pair<double, int>> set_eval;
  bool screenshot = false;
  bool reset_camera = false;
  int snap_delta = 0;             // -1 previous view, +1 next
  std::optional<int> snap_split;  // 0 train, 1 test
  bool unsnap = false;
  std::optional<bool> fly;
  std::optional<double> fov;      // radians
  bool clear_inspection = false;
};

}  // namespace pleno::ui
