// Faults: a full disk while saving a snapshot or writing frames (injected through
// core/util/fault_injection.h, and for real on a tiny tmpfs when the test may mount one), and
// exceptions inside training steps. Each must give an error naming the file, leave the previous
// file intact (bit for bit) and leave no temporary behind; the session must keep serving.
#include <gtest/gtest.h>
#include <sys/mount.h>

#include <algorithm>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <functional>
#include <thread>

#include "core/data/dataset_io.h"
#include "core/util/error.h"
#include "core/util/fault_injection.h"
#include "core/util/file_util.h"
#include "core/image/image_io.h"
#include "core/util/log.h"
#include "core/nerf/session.h"
#include "core/nerf/snapshot.h"
#include "core/nerf/trainer.h"
#include "tests/bad_input_corpus.h"
#include "tests/temp_dir.h"

namespace pleno {
namespace {

using test::TempDir;
namespace fs = std::filesystem;

std::string test_name() { return ::testing::UnitTest::GetInstance()->current_test_info()->name(); }

// Disarms every injected fault when the test ends, whatever happens.
struct FaultGuard {
  ~FaultGuard() {
    set_write_fault_after_bytes(-1);
    set_step_fault_after(0);
  }
};

// Files in dir other than the ones named.
std::vector<std::string> other_files(const fs::path& dir, const std::vector<std::string>& expected) {
  std::vector<std::string> out;
  for (const auto& e : fs::directory_iterator(dir)) {
    const std::string n = e.path().filename().string();
    if (std::find(expected.begin(), expected.end(), n) == expected.end()) out.push_back(n);
  }
  return out;
}

Snapshot snapshot_with(float first) {
  Snapshot s = test::tiny_snapshot();
  s.params[0] = first;
  return s;
}

std::string error_of(const std::function<void()>& fn) {
  try {
    fn();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

void expect_contains(const std::string& m, const std::vector<std::string>& parts) {
  ASSERT_FALSE(m.empty()) << "no error";
  EXPECT_EQ(m.find('\n'), std::string::npos) << m;
  for (const std::string& p : parts) EXPECT_NE(m.find(p), std::string::npos) << "'" << p << "' not in: " << m;
}

// ---- injected disk full ----

TEST(WriteFault, SnapshotSaveFailsAtEveryPointAndThePreviousStaysIntact) {
  FaultGuard guard;
  TempDir dir(test_name());
  const std::string path = (dir.path / "snapshot.pleno").string();
  save_snapshot(path, snapshot_with(1.0f));
  const std::vector<uint8_t> before = test::read_bytes_file(path);
  const int64_t size = int64_t(serialize_snapshot(snapshot_with(2.0f)).size());
  for (int64_t budget : {int64_t(0), int64_t(1), int64_t(20), size / 2, size - 4, size - 1}) {
    set_write_fault_after_bytes(budget);
    const std::string m = error_of([&] { save_snapshot(path, snapshot_with(2.0f)); });
    set_write_fault_after_bytes(-1);
    expect_contains(m, {"snapshot.pleno", "write failed", "No space left on device"});
    EXPECT_EQ(test::read_bytes_file(path), before) << "budget " << budget;
    EXPECT_EQ(load_snapshot(path).params[0], 1.0f);
    EXPECT_EQ(other_files(dir.path, {"snapshot.pleno"}), std::vector<std::string>{}) << "budget " << budget;
  }
  // Exactly enough room: the save goes through.
  set_write_fault_after_bytes(size);
  save_snapshot(path, snapshot_with(2.0f));
  set_write_fault_after_bytes(-1);
  EXPECT_EQ(load_snapshot(path).params[0], 2.0f);
}

TEST(WriteFault, TheBudgetIsSharedByConsecutiveWrites) {
  FaultGuard guard;
  TempDir dir(test_name());
  set_write_fault_after_bytes(25);
  write_file_atomic((dir.path / "a.txt").string(), std::string(10, 'a'));
  write_file_atomic((dir.path / "b.txt").string(), std::string(15, 'b'));
  expect_contains(error_of([&] { write_file_atomic((dir.path / "c.txt").string(), "c"); }), {"c.txt", "No space left"});
  set_write_fault_after_bytes(-1);
  EXPECT_FALSE(fs::exists(dir.path / "c.txt"));
  EXPECT_EQ(other_files(dir.path, {"a.txt", "b.txt"}), std::vector<std::string>{});
}

TEST(WriteFault, FrameWritersFailCleanlyAndKeepThePreviousFrame) {
  FaultGuard guard;
  TempDir dir(test_name());
  ImageF img(32, 24, 3);
  for (size_t i = 0; i < img.data.size(); ++i) img.data[i] = float((i * 37) % 101) / 100.0f;
  ImageU16 img16(8, 8, 4, 1234);
  const std::vector<std::string> names = {"f.png", "f.jpg", "f.exr", "f16.png", "plain.exr"};
  auto write_all = [&] {
    for (const char* n : {"f.png", "f.jpg", "f.exr"}) write_image((dir.path / n).string(), img);
    write_png((dir.path / "f16.png").string(), img16);
    write_exr((dir.path / "plain.exr").string(), make_exr(img), /*half=*/true);
  };
  write_all();
  std::vector<std::vector<uint8_t>> before;
  for (const std::string& n : names) before.push_back(test::read_bytes_file(dir.path / n));
  for (const std::string& n : names) {
    set_write_fault_after_bytes(40);
    const fs::path p = dir.path / n;
    std::string m;
    if (n == "f16.png")
      m = error_of([&] { write_png(p.string(), ImageU16(8, 8, 4, 999)); });
    else if (n == "plain.exr")
      m = error_of([&] { write_exr(p.string(), make_exr(resize(img, 16, 12)), true); });
    else
      m = error_of([&] { write_image(p.string(), resize(img, 16, 12)); });
    set_write_fault_after_bytes(-1);
    expect_contains(m, {n, "write failed"});
  }
  for (size_t i = 0; i < names.size(); ++i) EXPECT_EQ(test::read_bytes_file(dir.path / names[i]), before[i]) << names[i];
  EXPECT_EQ(other_files(dir.path, names), std::vector<std::string>{});
  // Frames that fit still decode as before.
  EXPECT_EQ(read_image((dir.path / "f.png").string()).width, 32);
}

// (tests/app/test_faults.cpp arms the same fault through PLENO_FAULT_WRITE_AFTER_BYTES.)
TEST(WriteFault, AllowanceFollowsTheBudget) {
  FaultGuard guard;
  set_write_fault_after_bytes(15);
  EXPECT_EQ(injected_write_allowance(10), 10u);
  EXPECT_EQ(injected_write_allowance(10), 5u);
  EXPECT_EQ(injected_write_allowance(10), 0u);
  set_write_fault_after_bytes(-1);
  EXPECT_EQ(injected_write_allowance(10), 10u);
}

// Temporaries of killed writers are cleaned up by the next save; live ones are left alone.
TEST(WriteFault, StaleTemporariesOfDeadProcessesAreRemovedByTheNextSave) {
  TempDir dir(test_name());
  const std::string path = (dir.path / "snapshot.pleno").string();
  // A pid that does not exist: larger than any pid_max Linux allows.
  test::write_text_file(dir.path / ".snapshot.pleno.tmp-99999999-0", "half a snapshot");
  const std::string mine = ".snapshot.pleno.tmp-" + std::to_string(::getpid()) + "-999";
  test::write_text_file(dir.path / mine, "another thread's save in progress");
  test::write_text_file(dir.path / ".other.pleno.tmp-99999999-0", "not ours");
  save_snapshot(path, snapshot_with(3.0f));
  EXPECT_FALSE(fs::exists(dir.path / ".snapshot.pleno.tmp-99999999-0"));
  EXPECT_TRUE(fs::exists(dir.path / mine));
  EXPECT_TRUE(fs::exists(dir.path / ".other.pleno.tmp-99999999-0"));
}

// ---- a real full disk: a 64 KiB tmpfs (needs CAP_SYS_ADMIN; skipped otherwise) ----

class TinyTmpfs : public ::testing::Test {
 protected:
  void SetUp() override {
    m_dir = std::make_unique<TempDir>(test_name());
    if (::mount("tmpfs", m_dir->path.c_str(), "tmpfs", MS_NOSUID | MS_NODEV, "size=64k") != 0)
      GTEST_SKIP() << "cannot mount a tmpfs here (" << std::strerror(errno) << "); the injected-fault tests cover this";
    m_mounted = true;
  }
  void TearDown() override {
    if (m_mounted) ::umount2(m_dir->path.c_str(), MNT_DETACH);
  }
  std::unique_ptr<TempDir> m_dir;
  bool m_mounted = false;
};

TEST_F(TinyTmpfs, SnapshotSaveOnAFullDiskFailsAndThePreviousStaysIntact) {
  const std::string path = (m_dir->path / "snapshot.pleno").string();
  save_snapshot(path, snapshot_with(1.0f));  // ~10 KB of 64
  const std::vector<uint8_t> before = test::read_bytes_file(path);
  Snapshot big = snapshot_with(2.0f);
  big.optimizer_state.assign(20000, 0.5f);  // +80 KB: cannot fit beside the old one
  expect_contains(error_of([&] { save_snapshot(path, big); }), {"snapshot.pleno", "No space left on device"});
  EXPECT_EQ(test::read_bytes_file(path), before);
  EXPECT_EQ(load_snapshot(path).params[0], 1.0f);
  EXPECT_EQ(other_files(m_dir->path, {"snapshot.pleno"}), std::vector<std::string>{});
  // Room again after the failure (the temporary was removed): a same-size save goes through.
  save_snapshot(path, snapshot_with(4.0f));
  EXPECT_EQ(load_snapshot(path).params[0], 4.0f);
}

TEST_F(TinyTmpfs, FramesOnAFullDiskFailWithAnError) {
  ImageU8 noise(200, 200, 3);  // incompressible: ~120 KB as PNG, ~30+ KB as JPEG
  uint32_t x = 12345;
  for (auto& v : noise.data) v = uint8_t((x = x * 1103515245u + 12345u) >> 24);
  for (const std::string n : {"frame.png", "frame.jpg"}) {
    std::string m;
    for (int i = 0; i < 8 && m.empty(); ++i) {  // until the disk is full
      const std::string p = (m_dir->path / (std::to_string(i) + n)).string();
      m = error_of([&] { n.ends_with(".png") ? write_png(p, noise) : write_jpeg(p, noise, 100); });
    }
    expect_contains(m, {n, "write failed"});
  }
  for (const auto& e : fs::directory_iterator(m_dir->path))
    EXPECT_NE(e.path().filename().string()[0], '.') << "temporary left: " << e.path();
}

// ---- exceptions inside training, and failed commands, in a Session ----

TrainerOptions small_options() {
  TrainerOptions o;
  o.field_overrides = test::tiny_field_config();
  o.target_samples = 4096;
  o.occupancy_resolution = 16;
  return o;
}

constexpr const char* kSmallScene = "builtin:default?size=16&views=4&test_views=1";

// Polls the session until pred(state) or the timeout; returns the last state.
std::shared_ptr<const SessionState> wait_for(const Session& s, const std::function<bool(const SessionState&)>& pred,
                                             double seconds = 60) {
  const auto t0 = std::chrono::steady_clock::now();
  auto st = s.state();
  while (!pred(*st) && std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() < seconds) {
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
    st = s.state();
  }
  return st;
}

TEST(SessionFaults, AnExceptionInATrainingStepBecomesTheErrorAndTheSessionKeepsServing) {
  FaultGuard guard;
  set_log_level(LogLevel::kQuiet);
  Session s;
  s.load_dataset(kSmallScene, small_options());
  s.wait_idle();
  ASSERT_TRUE(s.state()->error.empty()) << s.state()->error;
  set_step_fault_after(3);
  s.set_training(true);
  auto st = wait_for(s, [](const SessionState& x) { return !x.error.empty(); });
  EXPECT_NE(st->error.find("training stopped"), std::string::npos) << st->error;
  EXPECT_NE(st->error.find("injected fault"), std::string::npos) << st->error;
  EXPECT_EQ(st->step, 2);  // the third step failed before changing anything
  st = wait_for(s, [](const SessionState& x) { return !x.training; });
  EXPECT_FALSE(st->training);
  ASSERT_TRUE(st->model);
  // Still serving: a single step, then training resumes, a snapshot saves and loads.
  s.step_once();
  s.wait_idle();
  EXPECT_EQ(s.state()->step, 3);
  s.set_training(true);
  st = wait_for(s, [](const SessionState& x) { return x.step >= 6; });
  EXPECT_GE(st->step, 6);
  s.set_training(false);
  TempDir dir(test_name());
  const std::string path = (dir.path / "after.pleno").string();
  s.save_snapshot(path);
  s.wait_idle();
  EXPECT_EQ(load_snapshot(path).config.value("step", int64_t(0)), s.state()->step);
}

TEST(SessionFaults, AStepFaultInAStepCommandIsReportedToo) {
  FaultGuard guard;
  set_log_level(LogLevel::kQuiet);
  Session s;
  s.load_dataset(kSmallScene, small_options());
  s.wait_idle();
  set_step_fault_after(1);
  s.step_once();
  s.wait_idle();
  EXPECT_NE(s.state()->error.find("injected fault"), std::string::npos) << s.state()->error;
  EXPECT_EQ(s.state()->step, 0);
  s.step_once();
  s.wait_idle();
  EXPECT_EQ(s.state()->step, 1);
}

TEST(SessionFaults, ASaveOnAFullDiskIsReportedAndThePreviousSnapshotSurvives) {
  FaultGuard guard;
  set_log_level(LogLevel::kQuiet);
  TempDir dir(test_name());
  const std::string path = (dir.path / "session.pleno").string();
  Session s;
  s.load_dataset(kSmallScene, small_options());
  s.step_once();
  s.save_snapshot(path);
  s.wait_idle();
  const std::vector<uint8_t> before = test::read_bytes_file(path);
  s.step_once();
  s.wait_idle();
  set_write_fault_after_bytes(1000);
  s.save_snapshot(path);
  s.wait_idle();
  set_write_fault_after_bytes(-1);
  const auto st = s.state();
  expect_contains(st->error, {"session.pleno", "No space left on device"});
  EXPECT_EQ(test::read_bytes_file(path), before);
  EXPECT_EQ(load_snapshot(path).config.value("step", int64_t(0)), 1);
  EXPECT_EQ(other_files(dir.path, {"session.pleno"}), std::vector<std::string>{});
  s.step_once();
  s.wait_idle();
  EXPECT_EQ(s.state()->step, 3);
}

// A snapshot of kSmallScene after `steps` steps that says it trained for `seconds`.
Snapshot trained_snapshot(int steps, double seconds) {
  Trainer t(std::make_shared<const Dataset>(load_dataset(kSmallScene, DatasetOptions{})), small_options());
  for (int i = 0; i < steps; ++i) t.step();
  Snapshot snap = t.snapshot();
  snap.config["train_seconds"] = seconds;
  return snap;
}

// A loaded snapshot brings its step and training time; the clock goes on from there (the
// panel showed "step N 0.0 s", or the previous session's time, for a loaded snapshot).
TEST(Session, ALoadedSnapshotKeepsItsStepAndTrainingTime) {
  set_log_level(LogLevel::kQuiet);
  TempDir dir(test_name());
  const std::string path = (dir.path / "trained.pleno").string();
  // 123.5 s: far from anything this session's steps take.
  save_snapshot(path, trained_snapshot(3, 123.5));
  Session s;
  s.load_dataset(kSmallScene, small_options());
  for (int i = 0; i < 5; ++i) s.step_once();
  s.wait_idle();
  ASSERT_EQ(s.state()->step, 5);
  s.load_snapshot(path, "");
  s.wait_idle();
  auto st = s.state();
  ASSERT_TRUE(st->error.empty()) << st->error;
  EXPECT_EQ(st->step, 3);
  EXPECT_DOUBLE_EQ(st->train_seconds, 123.5);
  s.step_once();
  s.wait_idle();
  st = s.state();
  EXPECT_EQ(st->step, 4);
  EXPECT_GT(st->train_seconds, 123.5);
  EXPECT_LT(st->train_seconds, 123.5 + 60.0);
}

// Training publishes a model copy every publish interval of training time. A restarted clock
// (reset, new options, a loaded snapshot) restarts that schedule too: after a reset the view
// froze for as long as the previous run had trained. A pause publishes the model it stopped at.
TEST(Session, ModelCopiesFollowTheRestartedClockAndAPausePublishesTheLastStep) {
  set_log_level(LogLevel::kQuiet);
  TempDir dir(test_name());
  const std::string path = (dir.path / "trained.pleno").string();
  save_snapshot(path, trained_snapshot(1, 1000.0));  // the schedule's last copy will be at >= 1000 s
  Session s;
  s.load_dataset(kSmallScene, small_options());
  s.load_snapshot(path, "");
  s.step_once();
  s.wait_idle();
  ASSERT_TRUE(s.state()->error.empty()) << s.state()->error;
  EXPECT_EQ(s.state()->model_step, 2);
  s.reset();
  s.wait_idle();
  auto st = s.state();
  EXPECT_EQ(st->model_step, 0);
  const uint64_t after_reset = st->model_version;
  s.set_publish_interval(0.02);
  s.set_training(true);
  st = wait_for(s, [&](const SessionState& x) { return x.model_version > after_reset; });
  EXPECT_GT(st->model_version, after_reset) << "no model copy after " << st->train_seconds << " s of training";
  EXPECT_LT(st->train_seconds, 100.0);
  // Copies at most every interval; a pause brings the view the step training stopped at.
  s.set_publish_interval(1e9);
  const int64_t copied = st->model_step;
  wait_for(s, [&](const SessionState& x) { return x.step >= copied + 3; });
  s.set_training(false);
  s.wait_idle();
  st = s.state();
  EXPECT_FALSE(st->training);
  EXPECT_GE(st->step, 3);
  EXPECT_EQ(st->model_step, st->step);
}

// A bad dataset or snapshot leaves the session's dataset and model exactly as they were.
TEST(SessionFaults, FailedLoadsLeaveThePreviousDatasetAndModel) {
  set_log_level(LogLevel::kQuiet);
  TempDir dir(test_name());
  Session s;
  s.load_dataset(kSmallScene, small_options());
  s.step_once();
  s.wait_idle();
  const auto before = s.state();
  ASSERT_TRUE(before->model);
  ASSERT_TRUE(before->error.empty());
  const std::vector<float> params = before->model->params();
  int tried = 0;
  for (const test::BadInput& b : test::bad_input_corpus()) {
    if (b.name != "ngp_matrix_reflection" && b.name != "colmap_bin_zero_quaternion" && b.name != "snapshot_bad_crc" &&
        b.name != "snapshot_param_count_differs" && b.name != "blender_image_truncated_png")
      continue;
    const fs::path d = dir.path / b.name;
    fs::create_directories(d);
    const std::string what = b.make(d);
    if (b.kind == test::BadInput::Kind::kDataset)
      s.load_dataset(what, small_options());
    else
      s.load_snapshot(what, "");
    s.wait_idle();
    const auto st = s.state();
    ++tried;
    EXPECT_FALSE(st->error.empty()) << b.name;
    EXPECT_NE(st->error.find(b.expect[0]), std::string::npos) << st->error;
    EXPECT_FALSE(st->busy);
    EXPECT_EQ(st->dataset_source, kSmallScene) << b.name;
    EXPECT_EQ(st->dataset, before->dataset) << b.name;
    EXPECT_EQ(st->model, before->model) << b.name;
    EXPECT_EQ(st->model_version, before->model_version) << b.name;
    EXPECT_EQ(st->step, 1) << b.name;
  }
  EXPECT_EQ(tried, 5);
  EXPECT_EQ(s.state()->model->params(), params);
  s.step_once();
  s.wait_idle();
  EXPECT_EQ(s.state()->step, 2);
}

}  // namespace
}  // namespace pleno
