#include "ui/render_job_runner.h"

#include <filesystem>

#include "core/util/error.h"
#include "core/util/log.h"
#include "core/image/video_writer.h"

namespace fs = std::filesystem;

namespace pleno::ui {

namespace {

bool ends_with_ci(const std::string& s, const std::string& suffix) {
  if (s.size() < suffix.size()) return false;
  for (size_t i = 0; i < suffix.size(); ++i)
    if (std::tolower(static_cast<unsigned char>(s[s.size() - suffix.size() + i])) != suffix[i]) return false;
  return true;
}

}  // namespace

RenderJobRunner::~RenderJobRunner() {
  m_cancel = true;
  join();
}

void RenderJobRunner::join() {
  if (m_thread.joinable()) m_thread.join();
}

std::shared_ptr<const RenderJobStatus> RenderJobRunner::status() const {
  std::lock_guard<std::mutex> lock(m_mutex);
  return m_status;
}

void RenderJobRunner::publish(const RenderJobStatus& s) {
  auto next = std::make_shared<const RenderJobStatus>(s);
  std::lock_guard<std::mutex> lock(m_mutex);
  m_status = std::move(next);
}

bool RenderJobRunner::begin(RenderJobStatus::Kind kind, const std::string& output) {
  if (running()) return false;
  join();  // the previous job's thread has published its end and is returning
  m_cancel = false;
  RenderJobStatus s;
  s.kind = kind;
  s.running = true;
  s.output = output;
  s.serial = status()->serial + 1;
  publish(s);
  return true;
}

void RenderJobRunner::cancel() {
  m_cancel = true;
}

bool RenderJobRunner::start_video(std::shared_ptr<const NerfModel> model, RenderJob job) {
  if (!begin(RenderJobStatus::Kind::kVideo, job.out)) return false;
  const RenderJobStatus start = *status();
  m_thread = std::thread([this, model = std::move(model), job = std::move(job), start] {
    RenderJobStatus s = start;
    try {
      if (!model) throw Error("no trained model to render yet");
      if (job.out.empty()) throw Error("render: expected an output (a file ending in .mp4 or a folder)");
      validate_render_job(job);
      // A missing ffmpeg is found before any frame is rendered, not after all of them.
      if (is_video_path(job.out) && find_program("ffmpeg").empty())
        throw Error(job.out + ": ffmpeg not found: install it (apt-get install ffmpeg)");
      s.result = run_publishing(*model, job, s);
      s.cancelled = s.result.cancelled;
      s.output = s.result.output;
    } catch (const std::exception& e) {
      s.error = e.what();
      log_warn("render: " + s.error);
    }
    s.running = false;
    s.finished = true;
    publish(s);
  });
  return true;
}

RenderResult RenderJobRunner::run_publishing(const NerfModel& model, const RenderJob& job, RenderJobStatus& s) {
  return run_render_job(
      model, job,
      [&](const RenderProgress& p) {
        s.progress = p;
        publish(s);
      },
      &m_cancel);
}

bool RenderJobRunner::start_still(std::shared_ptr<const NerfModel> model, StillJob still) {
  if (!begin(RenderJobStatus::Kind::kStill, still.out)) return false;
  const RenderJobStatus start = *status();
  m_thread = std::thread([this, model = std::move(model), still = std::move(still), start] {
    RenderJobStatus s = start;
    std::string scratch;
    try {
      if (!model) throw Error("no trained model to render yet");
      const bool exr = ends_with_ci(still.out, ".exr");
      if (!exr && !ends_with_ci(still.out, ".png"))
        throw Error(still.out + ": expected a still image name ending in .png or .exr");
      RenderJob job;
      job.path.keys.push_back(CameraKey::from_pose(still.c2w, still.fov_y, 0.0));
      job.width = still.width;
      job.height = still.height;
      job.frames = 1;
      job.spp = still.spp;
      job.background = still.background;
      job.format = exr ? FrameFileFormat::kExr : FrameFileFormat::kPng;
      job.modes =
          exr ? std::vector<FrameMode>{FrameMode::kRgb, FrameMode::kDepth} : std::vector<FrameMode>{FrameMode::kRgb};
      job.overwrite = true;
      // Beside the output, so the final rename stays on one file system.
      scratch = still.out + ".still";
      job.out = scratch;
      s.result = run_publishing(*model, job, s);
      s.cancelled = s.result.cancelled;
      if (!s.cancelled) {
        std::error_code ec;
        fs::rename(frame_file(scratch, 0, FrameMode::kRgb, job.format), still.out, ec);
        if (ec) throw Error(still.out + ": cannot write the still: " + ec.message());
      }
    } catch (const std::exception& e) {
      s.error = e.what();
      log_warn("save still: " + s.error);
    }
    if (!scratch.empty()) {
      std::error_code ec;
      fs::remove_all(scratch, ec);
    }
    s.running = false;
    s.finished = true;
    publish(s);
  });
  return true;
}

}  // namespace pleno::ui
