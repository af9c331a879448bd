#pragma once
// The viewer's "Bake for fly-through" job: bakes a published model (core/export/bake.h) on its
// own thread and writes the .glb, publishing one immutable status (stage, progress, ETA, the
// result or the error) that the UI thread polls; Cancel stops it at the next chunk of texels.
#include <atomic>
#include <memory>
#include <mutex>
#include <string>
#include <thread>

#include "core/export/bake.h"
#include "core/nerf/nerf_model.h"

namespace pleno::ui {

struct BakeStatus {
  uint64_t serial = 0;  // of the job (0: none started)
  bool running = false;
  std::string stage;
  double fraction = 0;      // [0, 1]
  double elapsed = 0;       // seconds
  double eta = -1;          // seconds left (-1: unknown)
  std::string error;        // when it failed
  bool cancelled = false;
  std::string out_path;     // the .glb written
  BakeStats stats;
  std::shared_ptr<const BakedScene> scene;  // when done
};

class BakeRunner {
 public:
  ~BakeRunner();
  // false when a bake is already running.
  bool start(std::shared_ptr<const NerfModel> model, BakeOptions options, std::string out_path,
             Eigen::Vector3f background);
  void cancel();
  bool running() const;
  std::shared_ptr<const BakeStatus> status() const;

 private:
  void publish(const BakeStatus& s);
  mutable std::mutex m_mutex;
  std::shared_ptr<const BakeStatus> m_status = std::make_shared<BakeStatus>();
  std::atomic<bool> m_cancel{false};
  std::thread m_thread;
  uint64_t m_serial = 0;
};

}  // namespace pleno::ui
