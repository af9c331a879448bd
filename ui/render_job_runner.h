#pragma once
// The viewer's Render-video and Save-still work on a thread of its own, so the UI thread never
// waits for a frame. Both go through core/export/render_frames.h's run_render_job: a still is a
// one-frame job along a one-key path, rendered into a scratch folder beside the output whose
// frame file is then renamed to the output (same sub-pixel pattern, compositing and EXR channels
// as a video's frames).
// Progress and the outcome are published as one immutable status; errors (ffmpeg missing, an
// unwritable output, bad settings) end the job with a message, never an exception on the UI
// thread. One job at a time.
#include <atomic>
#include <memory>
#include <mutex>
#include <string>
#include <thread>

#include "core/nerf/nerf_model.h"
#include "core/export/render_frames.h"

namespace pleno::ui {

struct RenderJobStatus {
  enum class Kind { kNone, kVideo, kStill };
  Kind kind = Kind::kNone;
  bool running = false;
  bool finished = false;  // the last job ended (successfully, cancelled or with an error)
  bool cancelled = false;
  std::string error;   // empty unless the last job failed
  std::string output;  // file or folder written
  RenderProgress progress;
  RenderResult result;  // video jobs, when finished without error
  uint64_t serial = 0;  // increments with every started job
};

struct StillJob {
  Pose c2w = Pose::Identity();  // camera-to-world, OpenGL axes
  double fov_y = 0.6911;        // vertical field of view, radians
  int width = 512, height = 512;
  int spp = 1;
  Eigen::Vector3f background{1, 1, 1};
  std::string out;  // .png (rgb composited on the background) or .exr (R, G, B, A, Z as frames)
};

class RenderJobRunner {
 public:
  RenderJobRunner() = default;
  ~RenderJobRunner();  // cancels a running job and waits for it
  RenderJobRunner(const RenderJobRunner&) = delete;
  RenderJobRunner& operator=(const RenderJobRunner&) = delete;

  // Start a job unless one is running (then false, nothing changes). The model is shared, so
  // training may publish newer copies meanwhile.
  bool start_video(std::shared_ptr<const NerfModel> model, RenderJob job);
  bool start_still(std::shared_ptr<const NerfModel> model, StillJob job);
  void cancel();
  std::shared_ptr<const RenderJobStatus> status() const;
  bool running() const { return status()->running; }

 private:
  bool begin(RenderJobStatus::Kind kind, const std::string& output);
  void publish(const RenderJobStatus& s);
  // Runs the job on this thread, publishing its progress through `s`.
  RenderResult run_publishing(const NerfModel& model, const RenderJob& job, RenderJobStatus& s);
  void join();

  mutable std::mutex m_mutex;
  std::shared_ptr<const RenderJobStatus> m_status = std::make_shared<RenderJobStatus>();
  std::atomic<bool> m_cancel{false};
  std::thread m_thread;
};

}  // namespace pleno::ui
