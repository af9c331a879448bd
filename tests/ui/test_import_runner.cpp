// The viewer's import thread without a window: what a drop imports, the default dataset folder,
// and a failing import published as a message (the UI thread never sees an exception).
#include <gtest/gtest.h>
#include <stdlib.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <thread>

#include "core/image/image_io.h"
#include "tests/temp_dir.h"
#include "ui/import_panel.h"
#include "ui/import_runner.h"

namespace fs = std::filesystem;

namespace pleno::ui {
namespace {

std::string test_name() { return ::testing::UnitTest::GetInstance()->current_test_info()->name(); }

TEST(ImportRunner, WhatADropImports) {
  test::TempDir tmp(test_name());
  fs::create_directories(tmp.path / "photos");
  write_png((tmp.path / "photos" / "a.png").string(), ImageU8(8, 8, 3, 50));
  EXPECT_TRUE(should_import((tmp.path / "photos").string()));
  EXPECT_EQ(default_import_dir((tmp.path / "photos").string() + "/"), (tmp.path / "photos_pleno").string());
  std::ofstream(tmp.path / "photos" / "transforms.json") << "{}";
  EXPECT_FALSE(should_import((tmp.path / "photos").string()));  // already a dataset: loaded, not imported
  std::ofstream(tmp.path / "clip.MP4") << "x";
  EXPECT_TRUE(should_import((tmp.path / "clip.MP4").string()));
  EXPECT_EQ(default_import_dir((tmp.path / "clip.MP4").string()), (tmp.path / "clip_pleno").string());
  std::ofstream(tmp.path / "run.pleno") << "x";
  EXPECT_FALSE(should_import((tmp.path / "run.pleno").string()));
  fs::create_directories(tmp.path / "empty");
  EXPECT_FALSE(should_import((tmp.path / "empty").string()));
}

TEST(ImportRunner, FailureIsAPublishedMessage) {
  test::TempDir tmp(test_name());
  fs::create_directories(tmp.path / "photos");
  write_png((tmp.path / "photos" / "a.png").string(), ImageU8(8, 8, 3, 50));
  ImportPanelState panel;
  panel.input = (tmp.path / "photos").string();
  ImportOptions o = import_options_from_panel(panel);
  EXPECT_EQ(o.out_dir, (tmp.path / "photos_pleno").string());
  o.colmap = "/bin/true";
  ImportRunner runner;
  ASSERT_TRUE(runner.start(o));
  const auto t0 = std::chrono::steady_clock::now();
  while (!runner.status()->finished && std::chrono::steady_clock::now() - t0 < std::chrono::seconds(30))
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  const auto st = runner.status();
  ASSERT_TRUE(st->finished);
  EXPECT_FALSE(st->running);
  EXPECT_NE(st->error.find("1 image(s)"), std::string::npos) << st->error;  // one photo: too few for COLMAP
  EXPECT_EQ(st->done.size(), 1u);  // the frames stage finished before the failure
  EXPECT_FALSE(fs::exists(tmp.path / "photos_pleno" / "transforms.json"));
}

}  // namespace
}  // namespace pleno::ui
