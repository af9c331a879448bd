#include "ui/baked_runner.h"

#include <chrono>

#include "core/util/error.h"

namespace pleno::ui {

namespace {
double now_seconds() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}
}  // namespace

BakeRunner::~BakeRunner() {
  m_cancel = true;
  if (m_thread.joinable()) m_thread.join();
}

bool BakeRunner::running() const { return status()->running; }

std::shared_ptr<const BakeStatus> BakeRunner::status() const {
  std::lock_guard<std::mutex> lock(m_mutex);
  return m_status;
}

void BakeRunner::publish(const BakeStatus& s) {
  auto p = std::make_shared<const BakeStatus>(s);
  std::lock_guard<std::mutex> lock(m_mutex);
  m_status = std::move(p);
}

void BakeRunner::cancel() { m_cancel = true; }

bool BakeRunner::start(std::shared_ptr<const NerfModel> model, BakeOptions options, std::string out_path,
                       Eigen::Vector3f background) {
  if (running() || !model) return false;
  if (m_thread.joinable()) m_thread.join();
  m_cancel = false;
  BakeStatus s;
  s.serial = ++m_serial;
  s.running = true;
  s.stage = "starting";
  s.out_path = out_path;
  publish(s);
  m_thread = std::thread([this, model, options, out_path, background, s]() mutable {
    const double t0 = now_seconds();
    options.cancel = &m_cancel;
    options.progress = [&](const std::string& stage, double f) {
      BakeStatus p = s;
      p.stage = stage;
      p.fraction = f;
      p.elapsed = now_seconds() - t0;
      p.eta = f > 0.02 ? p.elapsed * (1 - f) / f : -1;
      publish(p);
    };
    BakeStatus end = s;
    try {
      ModelBakeSource source(*model);
      auto scene = std::make_shared<BakedScene>(bake(source, options, &end.stats));
      scene->background = background;
      end.stage = "writing";
      publish(end);
      write_baked_glb(out_path, *scene);
      end.scene = std::move(scene);
      end.stage = "done";
      end.fraction = 1;
    } catch (const BakeCancelled&) {
      end.cancelled = true;
      end.stage = "cancelled";
    } catch (const std::exception& e) {
      end.error = e.what();
      end.stage = "failed";
    }
    end.running = false;
    end.elapsed = now_seconds() - t0;
    end.eta = -1;
    publish(end);
  });
  return true;
}

}  // namespace pleno::ui
