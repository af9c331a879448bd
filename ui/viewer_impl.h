#pragma once
// The viewer's class, shared by ui/viewer.cpp (window, frame, panels, GL) and ui/script_verbs.cpp
// (its script verbs). Internal to ui/: `pleno view` goes through ui/viewer.h's run_viewer.
#include <imgui.h>

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include "core/export/baked_scene.h"
#include "core/nerf/probes.h"
#include "core/nerf/session.h"
#include "ui/baked_panel.h"
#include "ui/baked_renderer.h"
#include "ui/baked_runner.h"
#include "ui/camera_controller.h"
#include "ui/frame_stats.h"
#include "ui/gl.h"
#include "ui/gl_util.h"
#include "ui/image_fit_panel.h"
#include "ui/image_fit_runner.h"
#include "ui/image_pass.h"
#include "ui/import_panel.h"
#include "ui/import_runner.h"
#include "ui/overlay.h"
#include "ui/panels.h"
#include "ui/path_editor.h"
#include "ui/render_job_runner.h"
#include "ui/render_worker.h"
#include "ui/script.h"
#include "ui/script_verbs.h"
#include "ui/viewer.h"
#include "ui/viewer_state.h"

namespace pleno::ui {

inline double now_seconds() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

constexpr double kScriptWatchdog = 900.0;  // a script running longer than this is failed

// Results the render thread's probe jobs hand back; shared so a job outliving a click is safe.
struct ProbeMailbox {
  std::mutex mutex;
  std::optional<RayProfile> ray;
  std::optional<RadianceLobe> lobe;
  std::optional<DensitySlice> slice;
  std::optional<OccupancyPoints> occupancy;
  std::optional<double> bench_seconds;  // per frame, of the last bench_render
  double bench_samples_per_ray = 0;
};

// A rectangle in window (screen) pixels, origin top-left.
struct Rect {
  float x = 0, y = 0, w = 0, h = 0;
  bool contains(float px, float py) const { return px >= x && py >= y && px < x + w && py < y + h; }
};

class Viewer : public ScriptHost, public PathEditorHost {
 public:
  explicit Viewer(const ViewerOptions& opts) : m_opts(opts) {}
  ~Viewer() override;
  // Creates the window and GL state and queues the first session commands. Separate from the
  // constructor so the destructor cleans up whatever part of it succeeded.
  void init();
  int run();

  // ScriptHost
  int64_t script_training_step() override { return m_state ? m_state->step : 0; }
  bool script_render_refined() override;
  bool script_view_settled() override;
  bool script_session_idle() override;
  void script_mouse(float x, float y) override {
    m_inject.active = true;
    m_inject.mouse = ImVec2(x, y);
  }
  void script_button(int button, bool down) override {
    m_inject.active = true;
    m_inject.buttons[std::clamp(button, 0, 2)] = down;
  }
  void script_wheel(float notches) override { m_inject.wheel += notches; }
  void script_key(int key, bool down) override {
    if (key >= 0 && key < 512) m_inject.keys[key] = down;
  }
  // The viewer's verbs (ui/script_verbs.cpp), then the path editor's.
  Result script_command(const ScriptAction& a, int frame) override;
  static std::span<const ScriptVerb<Viewer>> script_verbs();
  static std::span<const ScriptVerb<Viewer>> script_settings();  // set KEY VALUE

  // PathEditorHost
  PathEditorState& path_editor() override { return m_path; }
  const CameraController& camera() const override { return m_camera; }
  void show_camera(const Pose& c2w, const Intrinsics& intrinsics) override;
  const Dataset* dataset() const override { return m_dataset.get(); }
  Eigen::Vector3f background() const override {
    return m_dataset ? m_dataset->background : Eigen::Vector3f(1, 1, 1);
  }
  bool has_model() const override { return m_model != nullptr; }
  bool start_video(RenderJob job) override { return m_render_job.start_video(m_model, std::move(job)); }
  bool start_still(StillJob job) override { return m_render_job.start_still(m_model, std::move(job)); }
  void cancel_render() override { m_render_job.cancel(); }
  std::shared_ptr<const RenderJobStatus> render_status() const override { return m_render_job.status(); }
  void pause_training_for_render() override;
  std::string resolve(const std::string& path) const override;
  double now_seconds() const override { return ui::now_seconds(); }

  static void drop_callback(GLFWwindow* window, int count, const char** paths);

 private:
  struct GlResources {
    ImagePass image;
    OverlayRenderer overlay;
    Texture lobe, slice;
    Texture fit_target, fit_reconstruction;
  };
  struct Injected {
    bool active = false;
    ImVec2 mouse{-1, -1};
    bool buttons[3] = {false, false, false};
    float wheel = 0;
    bool keys[512] = {};
  };

  void frame();
  void apply_injected_input();
  void on_state_change();
  void on_new_dataset(const Dataset& data);
  void handle_shortcuts(UiActions& act);
  void viewport_interaction(const Rect& viewport, UiActions& act);
  void apply_actions(const UiActions& act);
  // The trainer options a dataset the viewer loads starts from (the --scene it was given).
  TrainerOptions dataset_options() const {
    TrainerOptions o;
    o.scene = m_opts.scene;
    o.appearance_embedding = -1;  // auto, as the commands (core/nerf/appearance_choice.h)
    return o;
  }
  void snap(int split, int index);
  void update_render_request(const Rect& viewport);
  void poll_frame();
  void update_probes();
  void inspect_pixel(float mx, float my);
  void draw_scene(const Rect& viewport);
  void build_overlay(GeometryBatch& batch, bool for_render_half);
  void draw_panels(const Rect& left, const Rect& right, UiActions& act);
  void draw_viewport_hud(const Rect& viewport);
  // The baked scene (ui/baked_renderer.h): uploads `scene` and frames it when nothing else is
  // loaded; polls the bake job; the bench orbit (ViewerOptions::bench_seconds).
  void set_baked(std::shared_ptr<const BakedScene> scene, bool frame_camera);
  void poll_bake();
  void start_bake();
  bool baked_mode() const { return m_view.mode == RenderMode::kBaked; }
  void bench_orbit(double t);
  void finish_bench();
  // The frame shown is the current camera's at full resolution.
  bool view_refined() const;
  void draw_image_fit();
  // Camera path playback and the end of render jobs (ui/path_editor.h).
  void update_path(double dt);
  void take_screenshots();
  void save_render(const std::string& path);
  // Script verbs too long for their table entry (ui/script_verbs.cpp).
  Result script_capture(const ScriptAction& a, int frame);  // screenshot, screenshot_view, save_render
  Result script_bench_render(const ScriptAction& a, int frame);
  std::string report_json() const;

  ViewerOptions m_opts;
  GLFWwindow* m_window = nullptr;
  bool m_glfw_ready = false, m_imgui_ready = false;
  std::unique_ptr<GlResources> m_gl;

  Session m_session;
  RenderWorker m_worker;
  std::shared_ptr<ProbeMailbox> m_mail = std::make_shared<ProbeMailbox>();

  std::shared_ptr<const SessionState> m_state;
  std::shared_ptr<const Dataset> m_dataset;
  std::shared_ptr<const NerfModel> m_model;  // what is rendered (frozen when not following)
  uint64_t m_model_version = 0;
  std::shared_ptr<const RenderFrame> m_frame;
  uint64_t m_uploaded_serial = 0;
  float m_applied_share = -1;  // the training share last given to the session
  Rect m_image_rect, m_truth_rect;
  bool m_side_by_side = false;
  float m_depth_lo = 0, m_depth_hi = 1, m_samples_max = 64;

  CameraController m_camera;
  bool m_camera_moved = false;
  ViewSettings m_view;
  SnapState m_snap;
  InspectState m_inspect;
  TrainingPanelState m_train_panel;
  bool m_show_curves_window = false;
  ImageFitPanelState m_fit_panel;
  PathEditorState m_path;
  bool m_path_window = false;
  RenderJobRunner m_render_job;
  ImportRunner m_import;  // pleno import of a dropped folder or video
  ImportPanelState m_import_panel;
  uint64_t m_import_seen = 0;
  uint64_t m_import_framed = 0;  // the import whose first model the camera was framed on
  // The most cameras a running import's model showed (the live model, before the import ended).
  uint64_t m_import_live_serial = 0;
  size_t m_import_live_cameras = 0;
  double m_import_wait_start = 0;  // wait_import's start
  // The loaded dataset's sparse points (dataset_point_cloud_path), ready to draw; the error
  // when its PLY did not read (shown in the View panel; the dataset still trains).
  std::vector<ColoredVertex> m_dataset_points;
  std::string m_points_error;
  void load_dataset_points(const Dataset& data);
  void add_import_geometry(GeometryBatch& b);
  bool m_resume_training_after_render = false;
  uint64_t m_render_job_seen = 0;          // serial of the job whose end was handled
  std::unique_ptr<ImageFitRunner> m_fit;  // created when the window is first opened
  const ImageF* m_fit_target_uploaded = nullptr;
  const ImageF* m_fit_recon_uploaded = nullptr;
  std::string m_fit_error;  // e.g. an unreadable image path
  double m_last_ray_probe = 0, m_last_occ_probe = 0;
  uint64_t m_occ_model = 0;
  OccupancyPoints m_occupancy;
  int m_slice_axis_probed = -1;
  float m_slice_offset_probed = -1;

  FrameStats m_frame_times, m_frame_work;
  double m_last_frame_start = 0;
  double m_last_priority_check = 0;
  double m_last_input = 0;  // last frame with user (or scripted) input or camera motion
  double m_last_time = 0;
  ImVec2 m_press_pos{0, 0};
  bool m_pressing = false;

  std::unique_ptr<BakedRenderer> m_baked;
  std::shared_ptr<const BakedScene> m_baked_scene;
  BakeRunner m_bake;
  BakePanelState m_bake_panel;
  uint64_t m_bake_seen = 0;  // serial of the bake job whose end was handled
  std::string m_baked_error;
  double m_bake_wait_start = 0;  // wait_bake's start
  double m_bench_start = 0;
  std::vector<double> m_bench_frames;  // seconds per frame, swap and glFinish included
  // Process CPU seconds (all threads: UI and llvmpipe's) at the end of each bench frame.
  std::vector<double> m_bench_cpu;
  double m_bench_cpu_start = 0;
  int m_bench_warmup = 5;  // frames left before the timed ones

  std::optional<ScriptRunner> m_script;
  double m_script_start = 0;
  double m_script_watchdog = kScriptWatchdog;  // `watchdog SECONDS` raises it for long runs
  Injected m_inject;
  // Window captures to write at the end of the frame; with a rectangle, only that part.
  std::vector<std::pair<std::string, std::optional<Rect>>> m_pending_window_shots;
  std::vector<std::string> m_dropped;
  std::string m_last_screenshot;
  bool m_quit = false;
};

}  // namespace pleno::ui
