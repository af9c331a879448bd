#pragma once
// The 2D image-fitting exercise run live: a coordinate MLP (with or without positional
// encoding) fitted to one image on a thread of its own, publishing immutable snapshots
// (target, current reconstruction, PSNR curve) for the viewer's image-fitting window.
#include <atomic>
#include <condition_variable>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "core/image/image.h"
#include "core/study/image_fit.h"

namespace pleno::ui {

struct ImageFitSnapshot {
  std::string label;              // e.g. "PE L=6"
  std::shared_ptr<const ImageF> target, reconstruction;  // RGB [0, 1]; shared, copies are cheap
  int64_t iteration = 0;
  double seconds = 0, psnr = 0;
  std::vector<float> curve_seconds, curve_psnr;  // full-image PSNR over training time
  std::vector<float> previous_seconds, previous_psnr;  // the run before this one, for comparison
  std::string previous_label;
  bool running = false;
  std::string error;
  uint64_t version = 0;
};

class ImageFitRunner {
 public:
  ImageFitRunner();
  ~ImageFitRunner();
  ImageFitRunner(const ImageFitRunner&) = delete;
  ImageFitRunner& operator=(const ImageFitRunner&) = delete;

  // Starts a new fit (the current one becomes the "previous" curve). Errors (bad config) are
  // reported in the snapshot, never thrown.
  void start(const ImageF& target_rgb, const ImageFitConfig& config, const std::string& label);
  void set_running(bool running);
  std::shared_ptr<const ImageFitSnapshot> snapshot() const;

 private:
  void run();
  void publish(bool with_images);

  mutable std::mutex m_mutex;
  std::condition_variable m_cv;
  std::shared_ptr<const ImageFitSnapshot> m_snapshot;
  std::unique_ptr<ImageFitter> m_pending;  // handed from start() to the thread
  std::string m_pending_label;
  ImageF m_pending_target;
  bool m_running = false;
  std::atomic<bool> m_stop{false};

  // Fit-thread only.
  std::unique_ptr<ImageFitter> m_fitter;
  ImageFitSnapshot m_work;
  std::thread m_thread;
};

}  // namespace pleno::ui
