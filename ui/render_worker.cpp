#include "ui/render_worker.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#if defined(__linux__)
#include <pthread.h>
#endif

#include "core/util/log.h"
#include "core/util/memory.h"
#include "core/camera/rays.h"
#include "ui/camera_controller.h"
#include "core/nerf/probes.h"

namespace pleno::ui {

namespace {
using Clock = std::chrono::steady_clock;
double now_seconds() { return std::chrono::duration<double>(Clock::now().time_since_epoch()).count(); }

constexpr int kRaysPerBand = 4096;          // upper bound of one band
constexpr double kBandSeconds = 0.03;       // target duration of one band
constexpr double kPublishInterval = 0.08;   // seconds between partial publishes of a level

bool same_intrinsics(const Intrinsics& a, const Intrinsics& b) {
  return a.width == b.width && a.height == b.height && a.fx == b.fx && a.fy == b.fy && a.cx == b.cx && a.cy == b.cy &&
         a.model == b.model;
}

// Nearest-neighbour resample of interleaved rows (keeps the old level visible under a new one).
void resample(const std::vector<float>& src, int sw, int sh, int c, std::vector<float>* dst, int dw, int dh) {
  std::vector<float> out(size_t(dw) * dh * c, 0.0f);
  if (!src.empty() && sw > 0 && sh > 0)
    for (int y = 0; y < dh; ++y) {
      const int sy = std::min(sh - 1, int(int64_t(y) * sh / dh));
      for (int x = 0; x < dw; ++x) {
        const int sx = std::min(sw - 1, int(int64_t(x) * sw / dw));
        for (int k = 0; k < c; ++k) out[(size_t(y) * dw + x) * c + k] = src[(size_t(sy) * sw + sx) * c + k];
      }
    }
  *dst = std::move(out);
}
}  // namespace

RenderWorker::RenderWorker() {
  m_thread = std::thread([this] {
#if defined(__linux__)
    pthread_setname_np(pthread_self(), "pleno-render");
#endif
    run();
  });
}

RenderWorker::~RenderWorker() {
  m_stop = true;
  m_cv.notify_all();
  if (m_thread.joinable()) m_thread.join();
}

void RenderWorker::submit(const RenderRequest& r) {
  std::lock_guard<std::mutex> lock(m_mutex);
  const bool camera_changed = !same_intrinsics(r.intrinsics, m_request.intrinsics) || r.c2w != m_request.c2w ||
                              r.normals != m_request.normals || r.background != m_request.background ||
                              (r.model == nullptr) != (m_request.model == nullptr);
  const bool model_changed = r.model != m_request.model;
  m_request = r;
  if (camera_changed) ++m_request_camera;
  if (model_changed) ++m_request_model;
  if (camera_changed || model_changed) m_cv.notify_all();
}

std::shared_ptr<const RenderFrame> RenderWorker::frame() const {
  std::lock_guard<std::mutex> lock(m_mutex);
  return m_published;
}

RenderStats RenderWorker::stats() const {
  std::lock_guard<std::mutex> lock(m_mutex);
  return m_stats;
}

void RenderWorker::post(const std::string& key, std::function<void()> job) {
  {
    std::lock_guard<std::mutex> lock(m_mutex);
    m_jobs[key] = std::move(job);
  }
  m_cv.notify_all();
}

bool RenderWorker::pending(const std::string& key) const {
  std::lock_guard<std::mutex> lock(m_mutex);
  return m_jobs.count(key) > 0 || m_running_job == key;
}

bool RenderWorker::settled(const NerfModel* model) const {
  std::lock_guard<std::mutex> lock(m_mutex);
  return m_settled && m_request.model.get() == model && m_settled_camera == m_request_camera &&
         m_settled_model == m_request_model;
}

void RenderWorker::publish(bool force) {
  const double t = now_seconds();
  if (!force && t - m_last_publish < kPublishInterval) return;
  m_last_publish = t;
  m_work.serial = ++m_serial;
  // Colormap ranges from a subsample of the whole picture (here, not on the UI thread): depth
  // 2nd..98th percentile of opaque pixels, samples per pixel 99th percentile.
  {
    std::vector<float> depths, samples;
    const size_t n = size_t(m_work.width) * size_t(m_work.height);
    const size_t stride = std::max<size_t>(1, n / 20000);
    for (size_t i = 0; i < n; i += stride) {
      if (m_work.rgba[i * 4 + 3] > 0.5f && std::isfinite(m_work.aux[i * 2])) depths.push_back(m_work.aux[i * 2]);
      samples.push_back(m_work.aux[i * 2 + 1]);
    }
    auto quantile = [](std::vector<float>& v, size_t percent) {
      auto k = v.begin() + std::ptrdiff_t(v.size() * percent / 100);
      std::nth_element(v.begin(), k, v.end());
      return *k;
    };
    m_work.has_depth_range = depths.size() > 8;
    if (m_work.has_depth_range) {
      m_work.depth_lo = quantile(depths, 2);
      m_work.depth_hi = std::max(quantile(depths, 98), m_work.depth_lo + 1e-3f);
    }
    if (!samples.empty()) m_work.samples_p99 = std::max(1.0f, quantile(samples, 99));
  }
  auto f = std::make_shared<const RenderFrame>(m_work);
  std::lock_guard<std::mutex> lock(m_mutex);
  m_published = std::move(f);
}

namespace {

// Sub-pixel offset of accumulation pass `pass` (0: the pixel centre), in [-0.5, 0.5)^2: the
// Halton sequence in bases 2 and 3, which covers the pixel evenly for any number of passes.
Eigen::Vector2f pass_jitter(int pass) {
  auto halton = [](int i, int base) {
    float f = 1, r = 0;
    for (; i > 0; i /= base) {
      f /= float(base);
      r += f * float(i % base);
    }
    return r;
  };
  if (pass <= 0) return Eigen::Vector2f::Zero();
  return {halton(pass, 2) - 0.5f, halton(pass, 3) - 0.5f};
}

}  // namespace

void RenderWorker::render_band(const RenderRequest& req, const Intrinsics& level, int y0, int y1, int pass) {
  Intrinsics band = level;
  band.height = y1 - y0;
  band.cy = level.cy - y0;  // the lens model acts after subtracting the principal point
  // Shifting the principal point by -j moves every pixel's sample point by +j pixels.
  const Eigen::Vector2f j = pass_jitter(pass);
  band.cx -= j.x();
  band.cy -= j.y();
  RenderOptions opts;
  opts.background = req.background;
  opts.max_samples_per_ray = req.max_samples_per_ray;
  // The live view marches at the training step, not the renders' finer one: frame time.
  opts.march_steps = req.model->march_steps();
  // One ray a pixel a pass: the still camera's jittered passes average over the pixel already,
  // for a model trained on several rays a pixel too.
  opts.pixel_rays = 1;
  const RenderedImage img = req.model->render(band, req.c2w, opts);
  const int w = level.width;
  if (pass > 0) {
    // Running mean over the passes.
    const float a = 1.0f / float(pass + 1);
    for (int y = y0; y < y1; ++y)
      for (int x = 0; x < w; ++x) {
        const size_t src = size_t(y - y0) * w + x, dst = size_t(y) * w + x;
        for (int c = 0; c < 3; ++c) m_work.rgba[dst * 4 + c] += a * (img.rgb.data[src * 3 + c] - m_work.rgba[dst * 4 + c]);
        m_work.rgba[dst * 4 + 3] += a * (img.opacity[src] - m_work.rgba[dst * 4 + 3]);
      }
    return;
  }
  for (int y = y0; y < y1; ++y)
    for (int x = 0; x < w; ++x) {
      const size_t src = size_t(y - y0) * w + x, dst = size_t(y) * w + x;
      for (int c = 0; c < 3; ++c) m_work.rgba[dst * 4 + c] = img.rgb.data[src * 3 + c];
      m_work.rgba[dst * 4 + 3] = img.opacity[src];
      m_work.aux[dst * 2] = img.depth[src];
      m_work.aux[dst * 2 + 1] = img.samples[src];
    }
  if (!req.normals) return;
  // Normals by the renderer's rule (core/nerf/probes.h), so this mode and `pleno render --modes
  // normals` mask and shade the same pixels.
  pixel_normals(*req.model, level, req.c2w, y0, y1, m_work.rgba.data() + 3, 4, m_work.aux.data(), 2,
                m_work.normals.data());
}

RenderStep plan_render_step(const RenderProgress& p, uint64_t camera, uint64_t model, int accumulate) {
  if (camera != p.camera || !p.have_work) return RenderStep::kStartView;
  if (model != p.model) return p.complete ? RenderStep::kRedoLevel : RenderStep::kModelMidPass;
  if (!p.complete) return RenderStep::kContinue;
  if (p.downscale > 1.0) return RenderStep::kNextLevel;
  if (!p.refined) return RenderStep::kRefine;
  return p.passes >= std::max(1, accumulate) ? RenderStep::kIdle : RenderStep::kNextPass;
}

double first_downscale(double full_pixels, double pixels_per_second, double target_seconds, int max_downscale) {
  return std::clamp(std::sqrt(full_pixels / (pixels_per_second * target_seconds)), 1.0, double(max_downscale));
}

double next_downscale(double downscale) { return std::max(1.0, downscale / 2.0 < 1.4 ? 1.0 : downscale / 2.0); }

RenderProgress RenderWorker::progress() const {
  return {m_have_work, m_work_camera, m_work_model, m_work.downscale, m_work.complete, m_work.refined, m_work.passes};
}

void RenderWorker::start_pass() {
  // Rows [0, rows_done) of the level are this pass's; a restart starts a new upload sequence.
  m_work.complete = false;
  m_work.rows_done = 0;
  ++m_work.level_id;
  m_pass_clean = true;
  m_pass_model = m_work_model;
  m_level_start = now_seconds();
}

void RenderWorker::start_level(const RenderRequest& req, double downscale) {
  const Intrinsics& full = req.intrinsics;
  const int w = std::max(1, int(std::lround(full.width / downscale)));
  const int h = std::max(1, int(std::lround(full.height / downscale)));
  if (m_have_work) {
    resample(m_work.rgba, m_work.width, m_work.height, 4, &m_work.rgba, w, h);
    resample(m_work.aux, m_work.width, m_work.height, 2, &m_work.aux, w, h);
    if (req.normals) resample(m_work.normals, m_work.width, m_work.height, 3, &m_work.normals, w, h);
  } else {
    // Not yet rendered pixels show the background (transparent), not black.
    m_work.rgba.assign(size_t(w) * h * 4, 0.0f);
    for (size_t i = 0; i < size_t(w) * h; ++i)
      for (int c = 0; c < 3; ++c) m_work.rgba[i * 4 + c] = req.background[c];
    m_work.aux.assign(size_t(w) * h * 2, std::numeric_limits<float>::infinity());
  }
  if (!req.normals) m_work.normals.clear();
  else if (m_work.normals.size() != size_t(w) * h * 3) m_work.normals.assign(size_t(w) * h * 3, 0.0f);
  m_work.width = w;
  m_work.height = h;
  m_work.intrinsics = scale_intrinsics(full, w, h);
  m_work.downscale = double(full.width) / w;
  m_work.refined = false;
  m_work.passes = 0;
  start_pass();
}

void RenderWorker::start_view(const RenderRequest& req, uint64_t camera, uint64_t model, double rate) {
  // New viewpoint: start over at the dynamic resolution. A fresh buffer, no stale pixels.
  const double full_pixels = double(req.intrinsics.width) * req.intrinsics.height;
  const double ds = first_downscale(full_pixels, rate, req.target_seconds, req.max_downscale);
  m_have_work = false;
  m_work_camera = camera;
  m_work_model = model;
  m_work.camera_id = camera;
  m_work.c2w = req.c2w;
  m_work.full_res_once = false;
  start_level(req, ds);
  m_have_work = true;
  m_sequence_start = m_level_start;
}

void RenderWorker::redo_level() {
  // Same level again, band by band over the old pixels.
  m_work.refined = false;
  m_work.passes = 0;
  start_pass();
}

void RenderWorker::mark_refined() {
  m_work.refined = true;
  m_work.full_res_once = true;
  m_work.seconds_to_refined = now_seconds() - m_sequence_start;
  {
    std::lock_guard<std::mutex> lock(m_mutex);
    m_stats.last_refine_seconds = m_work.seconds_to_refined;
  }
  publish(true);
}

void RenderWorker::next_pass() {
  // Another jittered pass over the refined picture.
  start_pass();
}

void RenderWorker::finish_pass(const RenderRequest& req) {
  const double t = now_seconds();
  const bool full_res = m_work.downscale <= 1.0;
  if (full_res) m_work.full_res_once = true;
  if (full_res && (!m_pass_clean || m_pass_model != m_work_model)) {
    // The model changed during this full-resolution pass: wipe again with the current one.
    // (A coarser level just moves on: the next level re-renders every pixel anyway.)
    m_work.passes = 0;
    start_pass();
    publish(false);
    return;
  }
  m_work.complete = true;
  if (full_res) ++m_work.passes;
  {
    std::lock_guard<std::mutex> lock(m_mutex);
    m_stats.downscale = m_work.downscale;
    if (req.moving) {
      const double dt = t - m_last_preview;
      if (m_last_preview > 0 && dt < 2.0) m_stats.preview_fps = m_stats.preview_fps > 0 ? 0.8 * m_stats.preview_fps + 0.2 / dt : 1.0 / dt;
      m_last_preview = t;
    }
  }
  publish(true);
}

bool RenderWorker::render_bands(const RenderRequest& req, double rate) {
  // A moving camera's preview frame is rendered whole (it is small by construction); otherwise
  // one band per call so a new request interrupts quickly.
  const Intrinsics level = m_work.intrinsics;
  // Bands of about kBandSeconds at the measured rate (at most kRaysPerBand rays): the
  // latency of an interruption, and of a queued probe.
  const double band_rays = std::clamp(rate * kBandSeconds, 64.0, double(kRaysPerBand));
  const int rows = std::max(1, int(band_rays / std::max(1, level.width)));
  const double band_start = now_seconds();
  do {
    const int y1 = std::min(level.height, m_work.rows_done + rows);
    try {
      render_band(req, level, m_work.rows_done, y1, m_work.downscale <= 1.0 ? m_work.passes : 0);
    } catch (const std::exception& e) {
      log_warn(std::string("viewer render failed: ") + e.what());
      m_have_work = false;
      return false;
    }
    m_work.rows_done = y1;
  } while (req.moving && m_work.rows_done < level.height);
  {
    // Render rate from every band (not only whole levels), so the first level after a slow
    // start already picks a sensible dynamic resolution.
    const double spent = std::max(1e-4, now_seconds() - band_start);
    const double measured = double(level.width) * (req.moving ? level.height : rows) / spent;
    std::lock_guard<std::mutex> lock(m_mutex);
    m_stats.pixels_per_second =
        m_stats.pixels_per_second > 0 ? 0.7 * m_stats.pixels_per_second + 0.3 * measured : measured;
  }
  share_cpu(req, now_seconds() - band_start);
  return true;
}

void RenderWorker::share_cpu(const RenderRequest& req, double spent) {
  // Sleep in proportion to the work just done, or at least long enough for the training thread
  // to take the thread pool (its mutex is not fair); a camera change wakes it.
  const double share = std::clamp(double(req.training_share), 0.0, 0.95);
  const double nap = req.moving ? (share > 0 ? 0.001 : 0.0) : std::min(0.25, spent * share / (1.0 - share));
  if (nap <= 0) return;
  std::unique_lock<std::mutex> lock(m_mutex);
  const uint64_t cam_before = m_request_camera;
  m_cv.wait_for(lock, std::chrono::duration<double>(nap), [&] { return m_stop || m_request_camera != cam_before; });
}

void RenderWorker::run() {
  bool trimmed = true;  // free memory returned since the last pass
  while (!m_stop) {
    RenderRequest req;
    uint64_t cam = 0, mod = 0;
    std::function<void()> job;
    {
      std::unique_lock<std::mutex> lock(m_mutex);
      m_running_job.clear();
      auto idle = [&] {
        return m_request_camera == m_work_camera && m_request_model == m_work_model && m_have_work && m_work.refined &&
               m_work.passes >= std::max(1, m_request.accumulate);
      };
      auto wake = [&] { return m_stop || !m_jobs.empty() || (m_request.model && (!idle() || !m_have_work)); };
      m_settled = m_have_work && idle();
      m_settled_camera = m_work_camera;
      m_settled_model = m_work_model;
      if (!trimmed && !wake()) {
        // Going idle after a refinement: its full-resolution buffers go back to the OS.
        lock.unlock();
        release_free_memory();
        trimmed = true;
        lock.lock();
      }
      m_cv.wait(lock, wake);
      if (m_stop) break;
      if (!m_jobs.empty()) {
        auto it = m_jobs.begin();
        m_running_job = it->first;
        job = std::move(it->second);
        m_jobs.erase(it);
      } else {
        req = m_request;
        cam = m_request_camera;
        mod = m_request_model;
      }
    }
    if (job) {
      try {
        job();
      } catch (const std::exception& e) {
        log_warn(std::string("viewer probe failed: ") + e.what());
      }
      continue;
    }
    if (!req.model || req.intrinsics.width <= 0 || req.intrinsics.height <= 0) continue;
    trimmed = false;

    RenderStats stats;
    {
      std::lock_guard<std::mutex> lock(m_mutex);
      stats = m_stats;
    }
    const double rate = std::max(1e3, stats.pixels_per_second > 0 ? stats.pixels_per_second : 1e5);

    RenderStep step = plan_render_step(progress(), cam, mod, req.accumulate);
    if (step == RenderStep::kRefine) {
      mark_refined();
      step = plan_render_step(progress(), cam, mod, req.accumulate);
    }
    switch (step) {
      case RenderStep::kStartView: start_view(req, cam, mod, rate); break;
      case RenderStep::kRedoLevel:
        m_work_model = mod;
        redo_level();
        break;
      case RenderStep::kModelMidPass:
        m_work_model = mod;
        m_pass_clean = false;
        break;
      case RenderStep::kNextLevel: start_level(req, next_downscale(m_work.downscale)); break;
      case RenderStep::kNextPass: next_pass(); break;
      case RenderStep::kIdle: continue;
      case RenderStep::kRefine:
      case RenderStep::kContinue: break;
    }

    if (!render_bands(req, rate)) continue;
    if (m_work.rows_done >= m_work.intrinsics.height) finish_pass(req);
    else publish(false);
  }
}

}  // namespace pleno::ui
