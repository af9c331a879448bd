#pragma once
// The one thread-safe object between a front end (the viewer, the CLI) and training. Commands go
// in (load, start, pause, step, reset, set options, save/load snapshot); immutable published
// state comes out. Training runs on the session's own thread; state() never waits for a step.
#include <atomic>
#include <condition_variable>
#include <deque>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "core/data/dataset.h"
#include "core/nerf/nerf_model.h"
#include "core/nerf/trainer.h"

namespace pleno {

struct HistoryPoint {
  double seconds;    // training wall clock (evaluation excluded)
  int64_t step;
  double loss, train_psnr;
  double test_psnr;  // NaN when not evaluated at this point
};

// Everything a front end may read. Published as a whole; never mutated after publication.
struct SessionState {
  std::string dataset_source;
  std::shared_ptr<const Dataset> dataset;
  std::shared_ptr<const NerfModel> model;  // latest published copy (for rendering), may be null
  TrainerOptions options;
  bool training = false;                   // running (not paused)
  bool busy = false;                       // loading / saving in progress
  int64_t step = 0, skipped_steps = 0;
  double train_seconds = 0;
  double samples_per_second = 0, samples_per_ray = 0;
  double last_loss = 0, last_psnr = 0, last_test_psnr = 0;
  std::vector<HistoryPoint> history;
  std::string message;  // last status message ("saved ...")
  std::string error;    // last error, empty if none
  uint64_t model_version = 0;  // increments when `model` changes
  int64_t model_step = 0;      // the training step `model` is a copy of
};

class Session {
 public:
  Session();
  ~Session();
  Session(const Session&) = delete;
  Session& operator=(const Session&) = delete;

  std::shared_ptr<const SessionState> state() const;

  // Commands are queued and run in order on the training thread.
  void load_dataset(const std::string& spec, const TrainerOptions& options = {});
  void load_snapshot(const std::string& path, const std::string& dataset_spec);
  void save_snapshot(const std::string& path);
  void set_training(bool running);
  void step_once();
  void reset();
  void set_options(const TrainerOptions& options);  // takes effect by rebuilding the trainer (reset)
  // Seconds of wall clock between published model copies.
  void set_publish_interval(double seconds);
  // Pauses training for `seconds` out of each second budget (0..1) to leave CPU for rendering.
  void set_training_share(float share);
  // Test-set PSNR on up to `views` views every `seconds` of training (0 disables).
  void set_eval(double seconds, int views);

  // Blocks until every queued command has run (for scripts and tests).
  void wait_idle();
  // Whether every queued command has run (not blocking).
  bool idle() const;

 private:
  void run();
  void post(std::function<void()> fn);
  void publish(const std::function<void(SessionState&)>& edit);
  void publish_model();
  // The training clock (and the next test evaluation) starts at `seconds`; the history restarts.
  void restart_clock(double seconds);
  void train_one_step();

  mutable std::mutex m_state_mutex;
  std::shared_ptr<const SessionState> m_state;

  mutable std::mutex m_queue_mutex;
  std::condition_variable m_queue_cv, m_idle_cv;
  std::deque<std::function<void()>> m_queue;
  bool m_running_command = false;
  std::atomic<bool> m_stop{false};

  // Owned by the training thread only.
  std::shared_ptr<const Dataset> m_dataset;
  std::unique_ptr<Trainer> m_trainer;
  bool m_training = false;
  double m_train_seconds = 0, m_last_publish = -1e9, m_last_eval = 0;
  std::atomic<double> m_publish_interval{0.5};
  std::atomic<float> m_share{1.0f};
  std::atomic<double> m_eval_every{0.0};
  std::atomic<int> m_eval_views{4};
  std::vector<HistoryPoint> m_history;
  int64_t m_samples_window = 0;
  double m_seconds_window = 0;

  std::thread m_thread;
};

}  // namespace pleno
