#pragma once
// The viewer's render thread. The UI thread submits what it wants to see every frame (camera,
// model, options); this thread renders it progressively on the CPU and publishes immutable
// frames the UI uploads as textures. The UI thread never waits on a render.
//
// Progression: while the camera moves, one whole frame at a dynamic downscale chosen so a frame
// takes about the target time; when it stops, levels of halving downscale, each rendered in
// row bands, down to full resolution. A camera change interrupts between two bands (a few
// milliseconds); a new model (training published one) re-renders the current level band by band
// over the old pixels, so the picture updates without dropping resolution. At full resolution
// it then keeps going while nothing changes: passes with sub-pixel jitter (a Halton sequence)
// averaged into the picture, anti-aliasing edges and thin structures, up to `accumulate` passes.
#include <Eigen/Core>
#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "core/camera/camera.h"
#include "core/nerf/nerf_model.h"

namespace pleno::ui {

struct RenderRequest {
  std::shared_ptr<const NerfModel> model;  // null: nothing to render
  Intrinsics intrinsics;                   // full resolution
  Pose c2w = Pose::Identity();
  bool moving = false;                     // the camera changed this frame
  bool normals = false;                    // also compute density-gradient normals
  Eigen::Vector3f background{1, 1, 1};
  double target_seconds = 1.0 / 15.0;      // per preview frame while moving
  int max_downscale = 16;
  int max_samples_per_ray = 256;
  int accumulate = 8;                      // full-resolution passes averaged when still (1: none)
  // Fraction of the CPU training should get while the camera is still (0 when it is paused):
  // the render thread sleeps after each band so that it uses about (1 - share) of a core's time.
  // A moving camera is not throttled (the user is waiting for it).
  float training_share = 0;
};

struct RenderFrame {
  uint64_t serial = 0;       // increments with every publish
  uint64_t camera_id = 0;    // increments with every camera / size change
  int width = 0, height = 0;
  Intrinsics intrinsics;     // of this resolution
  Pose c2w = Pose::Identity();
  std::vector<float> rgba;     // [h * w * 4] rgb composited on the background, opacity
  std::vector<float> aux;      // [h * w * 2] expected depth (world units, +inf none), samples per pixel
  std::vector<float> normals;  // [h * w * 3] world-space unit normals, zero where none; empty if not asked
  double downscale = 1;        // full width / width
  bool complete = false;       // this level finished
  bool refined = false;        // full resolution finished for the current model
  bool full_res_once = false;  // a full-resolution pass finished since the camera last changed
  int passes = 0;              // full-resolution passes averaged into rgba (for the current model)
  double seconds_to_refined = 0;  // from the camera stopping to `refined`
  // Rows [0, rows_done) hold this pass of this level; level_id changes whenever the pixels may
  // change outside the rows that follow (a new level or pass), so a viewer that uploaded rows
  // [0, k) of the same level_id only needs rows [k, rows_done).
  int rows_done = 0;
  uint64_t level_id = 0;
  // Colormap ranges measured on the rendered rows (has_depth_range: enough opaque pixels).
  bool has_depth_range = false;
  float depth_lo = 0, depth_hi = 1, samples_p99 = 64;
};

struct RenderStats {
  double preview_fps = 0;         // frames per second of the moving-camera previews
  double pixels_per_second = 0;   // measured render rate (EMA)
  double downscale = 1;           // current dynamic downscale
  double last_refine_seconds = 0; // camera stop -> full resolution
};

// ---- progression: the render thread's decisions, without threads or pixels (tests/ui) ----

// Where the work frame stands.
struct RenderProgress {
  bool have_work = false;  // the frame holds a level of `camera`
  uint64_t camera = 0;     // request ids (RenderWorker bumps them on a change)
  uint64_t model = 0;
  double downscale = 1;    // of the current level (1: full resolution)
  bool complete = false;   // the level's current pass has every row
  bool refined = false;    // full resolution finished for the current model
  int passes = 0;          // full-resolution passes averaged so far
};

// What the render thread does before its next band, for a request's camera and model ids.
enum class RenderStep {
  kStartView,     // a new camera (or nothing rendered yet): fresh buffers at the dynamic downscale
  kRedoLevel,     // a new model over a finished level: the same level again, band by band
  kModelMidPass,  // a new model during a pass: it goes on (a full-resolution one is then redone)
  kRefine,        // full resolution just finished: the frame is refined (then plan again)
  kNextPass,      // another jittered full-resolution pass to average in
  kNextLevel,     // the next, finer level
  kContinue,      // the current pass goes on
  kIdle,          // refined with `accumulate` passes: nothing to do until something changes
};
RenderStep plan_render_step(const RenderProgress& p, uint64_t camera, uint64_t model, int accumulate);
// The first level of a new view: a downscale at which one frame takes about target_seconds at
// `pixels_per_second`, in [1, max_downscale].
double first_downscale(double full_pixels, double pixels_per_second, double target_seconds, int max_downscale);
// The level after `downscale`: half of it, or full resolution once that is within 1.4x.
double next_downscale(double downscale);

class RenderWorker {
 public:
  RenderWorker();
  ~RenderWorker();
  RenderWorker(const RenderWorker&) = delete;
  RenderWorker& operator=(const RenderWorker&) = delete;

  void submit(const RenderRequest& request);
  // Latest published frame (null before the first one).
  std::shared_ptr<const RenderFrame> frame() const;
  RenderStats stats() const;

  // Runs `job` on the render thread before the next band; a newer job with the same key
  // replaces one not yet started (e.g. a ray probe superseded by a newer click).
  void post(const std::string& key, std::function<void()> job);
  // Whether a job with this key is queued or running.
  bool pending(const std::string& key) const;
  // Whether the last submitted request, for `model`, is rendered to the end: full resolution
  // and every accumulation pass, so the picture no longer changes (scripts compare screenshots).
  bool settled(const NerfModel* model) const;

 private:
  void run();
  // The transitions of run()'s progression (RenderStep), each in one place.
  void start_view(const RenderRequest& req, uint64_t camera, uint64_t model, double rate);
  void start_level(const RenderRequest& req, double downscale);
  void start_pass();  // rows from 0 again with the current model (the reset every transition shares)
  void redo_level();
  void mark_refined();
  void next_pass();
  // After bands: the level's pass is done (publishes) or, a full-resolution pass that saw a
  // model change, starts over.
  void finish_pass(const RenderRequest& req);
  RenderProgress progress() const;
  // Renders the next band (a moving camera: the whole level) and measures the rate; false when
  // the render failed (the view starts over).
  bool render_bands(const RenderRequest& req, double rate);
  // Sleeps so that training gets its share of the CPU after `spent` seconds of rendering.
  void share_cpu(const RenderRequest& req, double spent);
  void publish(bool force);
  // Renders rows [y0, y1) of the level; pass > 0 renders with that pass's sub-pixel jitter and
  // averages it into rgba (depth, samples and normals stay those of pass 0).
  void render_band(const RenderRequest& req, const Intrinsics& level, int y0, int y1, int pass);

  mutable std::mutex m_mutex;
  std::condition_variable m_cv;
  RenderRequest m_request;
  uint64_t m_request_camera = 0;  // bumps on camera/size/option change
  uint64_t m_request_model = 0;   // bumps on model change
  std::shared_ptr<const RenderFrame> m_published;
  std::map<std::string, std::function<void()>> m_jobs;
  std::string m_running_job;
  RenderStats m_stats;
  std::atomic<bool> m_stop{false};
  // The render thread found the request it last planned for done (run(), under m_mutex).
  bool m_settled = false;
  uint64_t m_settled_camera = 0, m_settled_model = 0;

  // Render-thread only.
  RenderFrame m_work;
  bool m_have_work = false;     // m_work belongs to m_work_camera
  uint64_t m_work_camera = 0, m_work_model = 0;
  bool m_pass_clean = true;     // this pass of the level used one model throughout
  uint64_t m_pass_model = 0;
  double m_sequence_start = 0;  // when the camera last changed
  double m_level_start = 0;
  double m_last_preview = 0;
  uint64_t m_serial = 0;
  double m_last_publish = 0;
  std::thread m_thread;
};

}  // namespace pleno::ui
