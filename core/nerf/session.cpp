#include "core/nerf/session.h"

#include <chrono>
#include <cmath>

#include "core/data/dataset_io.h"
#include "core/util/error.h"
#include "core/nerf/evaluate.h"
#include "core/util/memory.h"
#include "core/util/fault_injection.h"
#include "core/util/log.h"
#include "core/nerf/snapshot.h"

namespace pleno {

Session::Session() : m_state(std::make_shared<SessionState>()) { m_thread = std::thread([this] { run(); }); }

Session::~Session() {
  m_stop = true;
  m_queue_cv.notify_all();
  if (m_thread.joinable()) m_thread.join();
}

std::shared_ptr<const SessionState> Session::state() const {
  std::lock_guard<std::mutex> lock(m_state_mutex);
  return m_state;
}

void Session::publish(const std::function<void(SessionState&)>& edit) {
  std::lock_guard<std::mutex> lock(m_state_mutex);
  auto next = std::make_shared<SessionState>(*m_state);
  edit(*next);
  m_state = std::move(next);
}

void Session::post(std::function<void()> fn) {
  {
    std::lock_guard<std::mutex> lock(m_queue_mutex);
    m_queue.push_back(std::move(fn));
  }
  m_queue_cv.notify_all();
}

void Session::wait_idle() {
  std::unique_lock<std::mutex> lock(m_queue_mutex);
  m_idle_cv.wait(lock, [&] { return m_queue.empty() && !m_running_command; });
}

bool Session::idle() const {
  std::lock_guard<std::mutex> lock(m_queue_mutex);
  return m_queue.empty() && !m_running_command;
}

void Session::publish_model() {
  if (!m_trainer) return;
  auto copy = std::make_shared<const NerfModel>(m_trainer->model());
  publish([&](SessionState& s) {
    s.model = copy;
    ++s.model_version;
    s.model_step = m_trainer->steps();
  });
  m_last_publish = m_train_seconds;
}

void Session::load_dataset(const std::string& spec, const TrainerOptions& options) {
  post([this, spec, options] {
    publish([&](SessionState& s) {
      s.busy = true;
      s.message = "loading " + spec;
    });
    auto data = std::make_shared<const Dataset>(pleno::load_dataset(spec, DatasetOptions{}));
    auto trainer = std::make_unique<Trainer>(data, options);
    // Only now, with everything loaded, replace the current session: a bad dataset leaves the
    // previous one untouched.
    m_dataset = data;
    m_trainer = std::move(trainer);
    restart_clock(0);
    publish([&](SessionState& s) {
      s.dataset_source = spec;
      s.dataset = data;
      s.options = options;
      s.step = 0;
      s.train_seconds = 0;
      s.history.clear();
      s.busy = false;
      s.error.clear();
      s.message = "loaded " + spec;
    });
    publish_model();
  });
}

void Session::load_snapshot(const std::string& path, const std::string& dataset_spec) {
  post([this, path, dataset_spec] {
    Snapshot snap = pleno::load_snapshot(path);
    std::shared_ptr<const Dataset> data = m_dataset;
    // Its own dataset is reloaded as it was trained (downscale, holdout); one given is loaded plainly.
    const RecordedDataset own =
        dataset_spec.empty() ? recorded_dataset(snap.config, path) : RecordedDataset{dataset_spec, DatasetOptions{}};
    if (!data || (!own.spec.empty() && !same_dataset_source(own.spec, data->source)))
      data = std::make_shared<const Dataset>(pleno::load_dataset(own.spec, own.options));
    auto trainer = std::make_unique<Trainer>(data, snap);
    m_dataset = data;
    m_trainer = std::move(trainer);
    // The clock goes on from the snapshot's training time (the panel showed "step N 0.0 s",
    // or the previous session's seconds, and the next evaluation came at the wrong time).
    restart_clock(m_trainer->train_seconds());
    publish([&](SessionState& s) {
      s.dataset_source = data->source;
      s.dataset = data;
      s.options = m_trainer->options();
      s.step = m_trainer->steps();
      s.train_seconds = m_train_seconds;
      s.history.clear();
      s.error.clear();
      s.message = "loaded snapshot " + path;
    });
    publish_model();
  });
}

void Session::save_snapshot(const std::string& path) {
  post([this, path] {
    if (!m_trainer) throw Error("nothing to save: no dataset loaded");
    pleno::save_snapshot(path, m_trainer->snapshot());
    publish([&](SessionState& s) { s.message = "saved " + path; });
  });
}

void Session::set_training(bool running) {
  post([this, running] {
    const bool was_training = m_training;
    m_training = running && m_trainer != nullptr;
    // Paused: the view and the inspectors get the model training stopped at (the last copy may
    // be up to a publish interval older), the one a save would write; published first, so that
    // a state that says "paused" holds it.
    if (was_training && !m_training && state()->model_step != m_trainer->steps()) publish_model();
    publish([&](SessionState& s) { s.training = m_training; });
  });
}

void Session::step_once() {
  post([this] {
    if (m_trainer) {
      train_one_step();
      publish_model();
    }
  });
}

void Session::reset() {
  post([this] {
    if (!m_dataset) return;
    m_trainer = std::make_unique<Trainer>(m_dataset, m_trainer ? m_trainer->options() : TrainerOptions{});
    restart_clock(0);
    publish([&](SessionState& s) {
      s.step = 0;
      s.train_seconds = 0;
      s.history.clear();
      s.message = "reset";
    });
    publish_model();
  });
}

void Session::set_options(const TrainerOptions& options) {
  post([this, options] {
    if (!m_dataset) return;
    m_trainer = std::make_unique<Trainer>(m_dataset, options);
    restart_clock(0);
    publish([&](SessionState& s) {
      s.options = options;
      s.step = 0;
      s.train_seconds = 0;
      s.history.clear();
    });
    publish_model();
  });
}

void Session::set_publish_interval(double seconds) { m_publish_interval = seconds; }
void Session::set_training_share(float share) { m_share = std::clamp(share, 0.05f, 1.0f); }
void Session::set_eval(double seconds, int views) {
  m_eval_every = seconds;
  m_eval_views = views;
}

void Session::restart_clock(double seconds) {
  m_train_seconds = seconds;
  m_last_eval = seconds;
  m_history.clear();
}

void Session::train_one_step() {
  check_injected_step_fault();  // test hook (core/util/fault_injection.h); a no-op unless armed
  StepStats st = m_trainer->step();
  m_train_seconds += st.seconds;
  m_samples_window += st.samples;
  m_seconds_window += st.seconds;
  HistoryPoint hp{m_train_seconds, st.step, st.loss, st.psnr, NAN};
  const double eval_every = m_eval_every;
  if (eval_every > 0 && m_train_seconds - m_last_eval >= eval_every) {
    const auto& views = m_dataset->test.empty() ? m_dataset->val : m_dataset->test;
    if (!views.empty()) {
      EvalOptions eo;
      eo.max_views = m_eval_views;
      hp.test_psnr = evaluate(m_trainer->model(), *m_dataset, views, eo).mean_psnr;
      release_free_memory();  // the evaluation's render buffers would otherwise stay resident
    }
    m_last_eval = m_train_seconds;
  }
  m_history.push_back(hp);
  const double sps = m_seconds_window > 0.5 ? m_samples_window / m_seconds_window : -1;
  if (sps >= 0) {
    m_samples_window = 0;
    m_seconds_window = 0;
  }
  publish([&](SessionState& s) {
    s.step = st.step;
    s.skipped_steps = m_trainer->skipped_steps();
    s.train_seconds = m_train_seconds;
    if (sps >= 0) s.samples_per_second = sps;
    s.samples_per_ray = m_trainer->mean_samples_per_ray();
    s.last_loss = st.loss;
    s.last_psnr = st.psnr;
    if (!std::isnan(hp.test_psnr)) s.last_test_psnr = hp.test_psnr;
    s.history = m_history;
  });
  if (m_train_seconds - m_last_publish >= m_publish_interval) publish_model();
}

void Session::run() {
  using clock = std::chrono::steady_clock;
  while (!m_stop) {
    std::function<void()> cmd;
    {
      std::unique_lock<std::mutex> lock(m_queue_mutex);
      if (m_queue.empty() && !m_training) {
        m_idle_cv.notify_all();
        m_queue_cv.wait_for(lock, std::chrono::milliseconds(50), [&] { return m_stop || !m_queue.empty(); });
      }
      if (m_stop) break;
      if (!m_queue.empty()) {
        cmd = std::move(m_queue.front());
        m_queue.pop_front();
        m_running_command = true;
      }
    }
    if (cmd) {
      try {
        cmd();
      } catch (const std::exception& e) {
        // A failed command reports and leaves the session as it was.
        log_error(e.what());
        publish([&](SessionState& s) {
          s.busy = false;
          s.error = e.what();
        });
      }
      std::lock_guard<std::mutex> lock(m_queue_mutex);
      m_running_command = false;
      if (m_queue.empty()) m_idle_cv.notify_all();
      continue;
    }
    if (m_training && m_trainer) {
      const auto t0 = clock::now();
      try {
        train_one_step();
      } catch (const std::exception& e) {
        m_training = false;
        log_error(std::string("training stopped: ") + e.what());
        publish([&](SessionState& s) {
          s.training = false;
          s.error = std::string("training stopped: ") + e.what();
        });
      }
      // Leave (1 - share) of the time to other work (the viewer's renders).
      const float share = m_share;
      if (share < 1.0f) {
        const double spent = std::chrono::duration<double>(clock::now() - t0).count();
        std::this_thread::sleep_for(std::chrono::duration<double>(spent * (1.0 - share) / share));
      }
    }
  }
}

}  // namespace pleno
