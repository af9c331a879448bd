// Faults seen from the command line: a full disk while `pleno train` saves its snapshot or
// `pleno eval` writes frames (injected with PLENO_FAULT_WRITE_AFTER_BYTES, core/util/fault_injection.h)
// exits 1 with the file named and the previous snapshot intact; `pleno train --save-every`
// killed with SIGKILL at random moments always leaves a snapshot that loads.
#include <gtest/gtest.h>
#include <signal.h>
#include <fcntl.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <random>
#include <thread>

#include "core/data/dataset_io.h"
#include "core/util/error.h"
#include "core/image/image_io.h"
#include "core/nerf/nerf_model.h"
#include "core/nerf/snapshot.h"
#include "core/nerf/trainer.h"
#include "tests/app/run_pleno.h"
#include "tests/bad_input_corpus.h"
#include "tests/temp_dir.h"

extern char** environ;

namespace pleno {
namespace {

using test::run_pleno;
using test::TempDir;
namespace fs = std::filesystem;

constexpr const char* kScene = "builtin:default?size=16&views=4&test_views=2";

std::string quoted(const std::string& s) { return "'" + s + "'"; }

// `VAR=VALUE pleno ARGS` through the shell, stderr merged.
test::RunResult run_pleno_with_env(const std::string& env, const std::string& args) {
  const std::string cmd = "env " + env + " " + std::string(PLENO_BINARY) + " " + args + " 2>&1";
  test::RunResult r;
  FILE* p = popen(cmd.c_str(), "r");
  if (!p) return r;
  char buf[4096];
  size_t n;
  while ((n = fread(buf, 1, sizeof(buf), p)) > 0) r.out.append(buf, n);
  const int status = pclose(p);
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

std::vector<std::string> temporaries(const fs::path& dir) {
  std::vector<std::string> out;
  for (const auto& e : fs::recursive_directory_iterator(dir))
    if (e.path().filename().string().find(".tmp-") != std::string::npos) out.push_back(e.path().string());
  return out;
}

// A snapshot of a trainer on kScene with a small field (`log2_size` hash entries per level), so
// CLI runs resumed from it are quick and their snapshots small.
std::string write_start_snapshot(const fs::path& dir, int log2_size, int levels) {
  auto data = std::make_shared<const Dataset>(load_dataset(kScene));
  TrainerOptions o;
  o.field_overrides = test::tiny_field_config();
  o.field_overrides["grid"]["log2_hashmap_size"] = log2_size;
  o.field_overrides["grid"]["n_levels"] = levels;
  o.field_overrides["grid"]["finest_resolution"] = 64;
  o.target_samples = 4096;
  o.occupancy_resolution = 16;
  Trainer t(data, o);
  t.step();
  const std::string path = (dir / "start.pleno").string();
  save_snapshot(path, t.snapshot());
  return path;
}

TEST(CliFaults, DiskFullWhileSavingTheSnapshotExitsOneAndKeepsThePreviousOne) {
  TempDir dir("cli_fault_save");
  const std::string start = write_start_snapshot(dir.path, 8, 2);
  const fs::path out = dir.path / "out";
  const std::string args = std::string("train '") + kScene + "' --resume " + quoted(start) + " --out " + quoted(out.string());
  test::RunResult r = run_pleno(args + " --steps 3");
  ASSERT_EQ(r.code, 0) << r.out;
  const fs::path snap = out / "snapshot.pleno";
  const std::vector<uint8_t> before = test::read_bytes_file(snap);
  ASSERT_FALSE(before.empty());
  // Room for what train writes before the snapshot (its config.json, if any) plus 100 bytes:
  // the snapshot cannot fit.
  std::error_code ec;
  const uintmax_t config = fs::exists(out / "config.json") ? fs::file_size(out / "config.json", ec) : 0;
  r = run_pleno_with_env("PLENO_FAULT_WRITE_AFTER_BYTES=" + std::to_string(config + 100), args + " --steps 6");
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("pleno: error: " + snap.string() + ": write failed: No space left on device"), std::string::npos)
      << r.out;
  EXPECT_EQ(test::read_bytes_file(snap), before);
  EXPECT_EQ(load_snapshot(snap.string()).config.value("step", int64_t(0)), 3);
  EXPECT_EQ(temporaries(out), std::vector<std::string>{});
}

TEST(CliFaults, DiskFullWhileWritingFramesExitsOneAndLeavesOnlyWholeFrames) {
  TempDir dir("cli_fault_frames");
  const std::string start = write_start_snapshot(dir.path, 8, 2);
  const fs::path renders = dir.path / "renders";
  // Room for less than the 2 x 2 frames (render + error image per view, ~0.5-1 KB each at 16x16).
  const test::RunResult r = run_pleno_with_env("PLENO_FAULT_WRITE_AFTER_BYTES=700",
                                               "eval " + quoted(start) + " '" + kScene + "' --out " + quoted(renders.string()));
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("pleno: error: " + renders.string()), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("write failed: No space left on device"), std::string::npos) << r.out;
  EXPECT_EQ(std::count(r.out.begin(), r.out.end(), '\n'), 1) << r.out;
  int frames = 0;
  if (fs::exists(renders))
    for (const auto& e : fs::directory_iterator(renders)) {
      EXPECT_EQ(e.path().filename().string().find(".tmp-"), std::string::npos) << e.path();
      EXPECT_NO_THROW(read_image(e.path().string())) << e.path();  // every frame present is whole
      ++frames;
    }
  EXPECT_LT(frames, 4);
}

// Starts `pleno ARGS...` with stdout and stderr discarded; returns its pid.
pid_t spawn_pleno(const std::vector<std::string>& args) {
  std::vector<std::string> argv_s = {PLENO_BINARY};
  argv_s.insert(argv_s.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (std::string& a : argv_s) argv.push_back(a.data());
  argv.push_back(nullptr);
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_addopen(&fa, STDOUT_FILENO, "/dev/null", O_WRONLY, 0);
  posix_spawn_file_actions_addopen(&fa, STDERR_FILENO, "/dev/null", O_WRONLY, 0);
  pid_t pid = -1;
  const int rc = posix_spawn(&pid, PLENO_BINARY, &fa, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&fa);
  return rc == 0 ? pid : -1;
}

// `pleno train --save-every` saves a snapshot after (nearly) every step, each resumed run starting
// from the last one's snapshot; SIGKILL at random moments must always leave one that loads. The
// snapshot is a few MB, so a good share of the kills land inside a save.
TEST(CliFaults, KilledAtRandomMomentsWhileSavingTheSnapshotAlwaysLoads) {
  TempDir dir("cli_fault_kill");
  const std::string start = write_start_snapshot(dir.path, 15, 8);
  const fs::path out = dir.path / "out";
  const fs::path snap = out / "snapshot.pleno";
  const test::RunResult first =
      run_pleno(std::string("train '") + kScene + "' --resume " + quoted(start) + " --steps 2 --out " + quoted(out.string()));
  ASSERT_EQ(first.code, 0) << first.out;
  const double mb = double(fs::file_size(snap)) / (1 << 20);
  std::mt19937 rng(20240601);  // fixed: the same kill moments every run
  std::uniform_int_distribution<int> delay_ms(150, 1500);
  int64_t last_step = load_snapshot(snap.string()).config.value("step", int64_t(0));
  int interrupted_saves = 0, advanced = 0;
  constexpr int kKills = 10;
  for (int k = 0; k < kKills; ++k) {
    const pid_t pid = spawn_pleno({"train", kScene, "--resume", snap.string(), "--seconds", "600", "--save-every", "0.001",
                                   "--out", out.string()});
    ASSERT_GT(pid, 0);
    std::this_thread::sleep_for(std::chrono::milliseconds(delay_ms(rng)));
    ASSERT_EQ(::kill(pid, SIGKILL), 0);
    int status = 0;
    ASSERT_EQ(::waitpid(pid, &status, 0), pid);
    EXPECT_TRUE(WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL) << "exited early, status " << status;
    // The snapshot at the path is always a whole one (the old or a new), whatever the moment.
    Snapshot s;
    ASSERT_NO_THROW(s = load_snapshot(snap.string())) << "kill " << k;
    ASSERT_NO_THROW(model_from_snapshot(s)) << "kill " << k;
    const int64_t step = s.config.value("step", int64_t(0));
    EXPECT_GE(step, last_step) << "kill " << k;
    advanced += step > last_step;
    last_step = step;
    for (const std::string& t : temporaries(out))  // this run's temporary: killed inside a save
      interrupted_saves += t.find(".tmp-" + std::to_string(pid) + "-") != std::string::npos;
  }
  std::printf("%d kills of `pleno train --save-every` (%.1f MB snapshots): %d inside a save (temporary left), %d after "
              "a new snapshot; every snapshot loaded\n",
              kKills, mb, interrupted_saves, advanced);
  EXPECT_GT(advanced, 0) << "no run got as far as saving: the kills came too early to test anything";
  // The next run that saves removes what the killed ones left, and its snapshot loads.
  const test::RunResult last = run_pleno("train '" + std::string(kScene) + "' --resume " + quoted(snap.string()) +
                                         " --steps " + std::to_string(last_step + 1) + " --out " + quoted(out.string()));
  ASSERT_EQ(last.code, 0) << last.out;
  EXPECT_EQ(temporaries(out), std::vector<std::string>{});
  EXPECT_EQ(load_snapshot(snap.string()).config.value("step", int64_t(0)), last_step + 1);
}

}  // namespace
}  // namespace pleno
