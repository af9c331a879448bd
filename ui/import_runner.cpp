#include "ui/import_runner.h"

#include <filesystem>

#include "core/data/dataset_blender.h"
#include "core/data/dataset_colmap.h"
#include "core/data/dataset_llff.h"
#include "core/data/dataset_transforms.h"
#include "core/util/error.h"
#include "core/util/log.h"

namespace fs = std::filesystem;

namespace pleno::ui {
namespace {
std::string minutes_seconds(double s) {
  const long t = long(s + 0.5);
  return strprintf("%ld:%02ld", t / 60, t % 60);
}
}  // namespace

std::string default_import_dir(const std::string& input) {
  fs::path p = fs::path(input).lexically_normal();
  if (p.filename().empty()) p = p.parent_path();
  std::error_code ec;
  if (fs::is_directory(p, ec)) return p.string() + "_pleno";
  return (p.parent_path() / (p.stem().string() + "_pleno")).string();
}

bool should_import(const std::string& path) {
  std::error_code ec;
  if (fs::is_directory(path, ec)) {
    if (is_blender_dataset(path) || is_transforms_dataset(path) || is_colmap_dataset(path) || is_llff_dataset(path))
      return false;
    try {
      return !list_photos(path).empty();
    } catch (const Error&) {
      return false;
    }
  }
  if (!fs::is_regular_file(path, ec)) return false;
  return is_video_file_name(path);
}

ImportRunner::~ImportRunner() {
  m_cancel = true;
  join();
}

void ImportRunner::join() {
  if (m_thread.joinable()) m_thread.join();
}

void ImportRunner::publish(const ImportStatus& s) {
  auto p = std::make_shared<const ImportStatus>(s);
  std::lock_guard<std::mutex> lock(m_mutex);
  m_status = std::move(p);
}

std::shared_ptr<const ImportStatus> ImportRunner::status() const {
  std::lock_guard<std::mutex> lock(m_mutex);
  return m_status;
}

bool ImportRunner::start(ImportOptions options) {
  if (running()) return false;
  join();
  m_cancel = false;
  ImportStatus s;
  s.running = true;
  s.input = options.input;
  s.out_dir = options.out_dir;
  s.serial = status()->serial + 1;
  publish(s);
  m_thread = std::thread([this, options, s]() mutable {
    ImportStatus st = s;
    options.cancel = &m_cancel;
    options.progress = [&](const ImportProgress& p) {
      st.progress = p;
      if (p.finished)
        st.done.push_back(p.name + (p.resumed ? ": done before" : ": " + minutes_seconds(p.elapsed)) +
                          (p.detail.empty() ? "" : " (" + p.detail + ")"));
      publish(st);
    };
    options.on_model = [&](const ImportedScene& scene) {
      st.registered = scene.registered.size();
      st.images = scene.registered.size() + scene.dropped.size();
      st.points = scene.points.size();
      st.scene = std::make_shared<const ImportedScene>(scene);
      publish(st);
    };
    try {
      run_import(options);
    } catch (const std::exception& e) {
      st.error = e.what();
      st.cancelled = m_cancel.load();
      if (st.cancelled) st.error.clear();
    }
    st.running = false;
    st.finished = true;
    publish(st);
    if (!st.error.empty()) log_warn("import failed: " + st.error);
  });
  return true;
}

void ImportRunner::cancel() { m_cancel = true; }

}  // namespace pleno::ui
