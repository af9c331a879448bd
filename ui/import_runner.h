#pragma once
// The viewer's `pleno import` (core/data/import_capture.h) on a thread of its own: a dropped
// folder of photos or a video (or the Import field) becomes a dataset while the UI keeps drawing.
// Progress and the outcome are published as one immutable status the UI thread reads each frame;
// a failure ends the job with its one-line message (never an exception on the UI thread). Cancel
// stops COLMAP / ffmpeg. One import at a time.
#include <atomic>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "core/data/import_capture.h"

namespace pleno::ui {

struct ImportStatus {
  bool running = false;
  bool finished = false;  // the last import ended (successfully, cancelled or with an error)
  bool cancelled = false;
  std::string input, out_dir;
  std::string error;                // empty unless the last import failed
  ImportProgress progress;          // the running stage
  std::vector<std::string> done;    // one line per finished stage ("features: 0:42")
  size_t registered = 0, images = 0, points = 0;  // once the model exists
  // The latest model (a mapper snapshot while mapping, then the mapped and refined ones): the
  // cameras and points the 3D view draws while importing. Null until the first snapshot.
  std::shared_ptr<const ImportedScene> scene;
  uint64_t serial = 0;              // increments with every started import
};

// The dataset folder an import of `input` writes by default: "<input>_pleno" beside a folder,
// "<video stem>_pleno" beside a video.
std::string default_import_dir(const std::string& input);
// True when a dropped path should be imported rather than loaded: a folder with photos but no
// dataset files, or a file that is not a snapshot, dataset JSON or image.
bool should_import(const std::string& path);

class ImportRunner {
 public:
  ImportRunner() = default;
  ~ImportRunner();  // cancels a running import and waits for it
  ImportRunner(const ImportRunner&) = delete;
  ImportRunner& operator=(const ImportRunner&) = delete;

  // Starts unless an import is running (then false). options.progress / cancel are set here.
  bool start(ImportOptions options);
  void cancel();
  std::shared_ptr<const ImportStatus> status() const;
  bool running() const { return status()->running; }

 private:
  void publish(const ImportStatus& s);
  void join();

  mutable std::mutex m_mutex;
  std::shared_ptr<const ImportStatus> m_status = std::make_shared<ImportStatus>();
  std::atomic<bool> m_cancel{false};
  std::thread m_thread;
};

}  // namespace pleno::ui
