// `pleno import` from the command line: its bad-input messages and exit codes (no COLMAP run).
#include <gtest/gtest.h>
#include <stdlib.h>

#include <filesystem>
#include <fstream>

#include "tests/app/run_pleno.h"
#include "tests/temp_dir.h"

namespace fs = std::filesystem;
using pleno::test::run_pleno;
using pleno::test::TempDir;

namespace {

std::string test_name() { return ::testing::UnitTest::GetInstance()->current_test_info()->name(); }

// Sets an environment variable for the scope (the pleno child inherits it).
struct ScopedEnv {
  std::string name, old;
  bool had;
  ScopedEnv(const char* n, const std::string& v) : name(n) {
    const char* o = std::getenv(n);
    had = o != nullptr;
    if (o) old = o;
    ::setenv(n, v.c_str(), 1);
  }
  ~ScopedEnv() {
    if (had)
      ::setenv(name.c_str(), old.c_str(), 1);
    else
      ::unsetenv(name.c_str());
  }
};

TEST(ImportCli, ColmapMissingOnPath) {
  TempDir tmp(test_name());
  fs::create_directories(tmp.path / "photos");
  std::ofstream(tmp.path / "photos" / "a.jpg") << "x";
  const std::string cmd = "import " + (tmp.path / "photos").string() + " --out " + (tmp.path / "ds").string();
  {
    ScopedEnv path("PATH", "/nonexistent");  // pleno itself is run by its full path
    const auto r = run_pleno(cmd);
    EXPECT_EQ(r.code, 1) << r.out;
    EXPECT_NE(r.out.find("COLMAP not found on PATH"), std::string::npos) << r.out;
    EXPECT_NE(r.out.find("apt-get install colmap"), std::string::npos) << r.out;
  }
  EXPECT_FALSE(fs::exists(tmp.path / "ds" / "transforms.json"));
}

TEST(ImportCli, EmptyFolderAndMissingInput) {
  TempDir tmp(test_name());
  fs::create_directories(tmp.path / "empty");
  ScopedEnv colmap("PLENO_COLMAP", "/bin/true");
  auto r = run_pleno("import " + (tmp.path / "empty").string() + " --out " + (tmp.path / "ds").string());
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("no photos found"), std::string::npos) << r.out;
  r = run_pleno("import " + (tmp.path / "missing").string() + " --out " + (tmp.path / "ds").string());
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("no such photo folder or video file"), std::string::npos) << r.out;
  r = run_pleno("import " + (tmp.path / "empty").string());  // --out is required
  EXPECT_EQ(r.code, 2) << r.out;
  r = run_pleno("import " + (tmp.path / "empty").string() + " --out x --matcher fastest");
  EXPECT_EQ(r.code, 2) << r.out;
}

TEST(ImportCli, UnreadableVideo) {
  TempDir tmp(test_name());
  std::ofstream(tmp.path / "clip.mov") << "not a video at all";
  ScopedEnv colmap("PLENO_COLMAP", "/bin/true");
  const auto r = run_pleno("import " + (tmp.path / "clip.mov").string() + " --out " + (tmp.path / "ds").string());
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("clip.mov"), std::string::npos) << r.out;
  EXPECT_TRUE(r.out.find("cannot read it as a video") != std::string::npos ||
              r.out.find("ffprobe not found") != std::string::npos)
      << r.out;
  EXPECT_FALSE(fs::exists(tmp.path / "ds" / "transforms.json"));
}

}  // namespace
