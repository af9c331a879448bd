#include "ui/image_fit_runner.h"

#include <chrono>

#if defined(__linux__)
#include <pthread.h>
#endif

namespace pleno::ui {

namespace {
constexpr double kPublishSeconds = 0.4;  // reconstruction + full-image PSNR refresh
double now_seconds() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}
}  // namespace

ImageFitRunner::ImageFitRunner() : m_snapshot(std::make_shared<ImageFitSnapshot>()) {
  m_thread = std::thread([this] {
#if defined(__linux__)
    pthread_setname_np(pthread_self(), "pleno-imagefit");
#endif
    run();
  });
}

ImageFitRunner::~ImageFitRunner() {
  m_stop = true;
  m_cv.notify_all();
  if (m_thread.joinable()) m_thread.join();
}

void ImageFitRunner::start(const ImageF& target, const ImageFitConfig& config, const std::string& label) {
  std::unique_ptr<ImageFitter> fitter;
  std::string error;
  try {
    fitter = std::make_unique<ImageFitter>(target, config);
  } catch (const std::exception& e) {
    error = e.what();
  }
  std::lock_guard<std::mutex> lock(m_mutex);
  if (!error.empty()) {
    auto s = std::make_shared<ImageFitSnapshot>(*m_snapshot);
    s->error = error;
    ++s->version;
    m_snapshot = s;
    return;
  }
  m_pending = std::move(fitter);
  m_pending_label = label;
  m_pending_target = target;
  m_running = true;
  m_cv.notify_all();
}

void ImageFitRunner::set_running(bool running) {
  std::lock_guard<std::mutex> lock(m_mutex);
  m_running = running;
  m_cv.notify_all();
}

std::shared_ptr<const ImageFitSnapshot> ImageFitRunner::snapshot() const {
  std::lock_guard<std::mutex> lock(m_mutex);
  return m_snapshot;
}

void ImageFitRunner::publish(bool with_images) {
  if (with_images && m_fitter) {
    m_work.reconstruction = std::make_shared<const ImageF>(m_fitter->render());
    m_work.psnr = m_fitter->evaluate_psnr();
    m_work.curve_seconds.push_back(float(m_fitter->train_seconds()));
    m_work.curve_psnr.push_back(float(m_work.psnr));
  }
  if (m_fitter) {
    m_work.iteration = m_fitter->iteration();
    m_work.seconds = m_fitter->train_seconds();
  }
  ++m_work.version;
  auto s = std::make_shared<const ImageFitSnapshot>(m_work);
  std::lock_guard<std::mutex> lock(m_mutex);
  m_snapshot = std::move(s);
}

void ImageFitRunner::run() {
  double last_publish = 0, last_status = 0;
  while (!m_stop) {
    bool running = false;
    {
      std::unique_lock<std::mutex> lock(m_mutex);
      m_cv.wait(lock, [&] { return m_stop || m_pending || (m_running && m_fitter); });
      if (m_stop) break;
      if (m_pending) {
        // A new run: the current curve becomes the comparison curve.
        m_work.previous_seconds = m_work.curve_seconds;
        m_work.previous_psnr = m_work.curve_psnr;
        m_work.previous_label = m_work.label;
        m_work.curve_seconds.clear();
        m_work.curve_psnr.clear();
        m_work.label = m_pending_label;
        m_work.target = std::make_shared<const ImageF>(std::move(m_pending_target));
        m_work.reconstruction.reset();
        m_work.error.clear();
        m_fitter = std::move(m_pending);
        last_publish = 0;
      }
      running = m_running;
      m_work.running = running;
    }
    if (!running || !m_fitter) continue;
    try {
      m_fitter->step();
      const double t = now_seconds();
      const bool images = t - last_publish > kPublishSeconds;
      if (images) last_publish = t;
      if (images || t - last_status > 0.1) {
        last_status = t;
        publish(images);
      }
    } catch (const std::exception& e) {
      m_work.error = e.what();
      m_work.running = false;
      {
        std::lock_guard<std::mutex> lock(m_mutex);
        m_running = false;
      }
      publish(false);
    }
  }
}

}  // namespace pleno::ui
