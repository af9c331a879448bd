// `pleno make-scene`: runs the binary, checks the files it writes load back, and its usage errors.
#include <gtest/gtest.h>

#include "tests/temp_dir.h"

#include "tests/app/run_pleno.h"
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

#include "core/data/builtin_scene.h"
#include "core/data/dataset_blender.h"
#include "core/data/import_capture.h"
#include "core/image/image_io.h"

namespace fs = std::filesystem;

namespace {

using Result = pleno::test::RunResult;

Result run(const std::string& args, bool merge_stderr = true) { return pleno::test::run_pleno(args, merge_stderr); }

using pleno::test::TempDir;

TEST(MakeSceneCli, WritesALoadableBlenderDataset) {
  TempDir dir("make_scene");
  const fs::path out = dir.path / "scene";
  const Result r = run("make-scene " + out.string() + " --views 3 --test-views 2 --size 24");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("3 train + 2 test"), std::string::npos) << r.out;
  for (const char* f : {"transforms_train.json", "transforms_test.json", "train/r_0.png", "train/r_2.png",
                        "train/r_0_depth.exr", "test/r_1.png", "test/r_1_depth.exr"})
    EXPECT_TRUE(fs::is_regular_file(out / f)) << f;
  EXPECT_FALSE(fs::exists(out / "train" / "r_3.png"));
  const pleno::Dataset ds = pleno::load_blender_dataset(out.string());
  EXPECT_EQ(ds.train.size(), 3u);
  EXPECT_EQ(ds.test.size(), 2u);
  EXPECT_EQ(ds.train[0].width(), 24);
  EXPECT_EQ(ds.train[0].channels(), 4);
  EXPECT_EQ(ds.train[0].depth.size(), 24u * 24u);
}

TEST(MakeSceneCli, PhotosWithoutPosesAndTheTrueCameras) {
  TempDir dir("make_scene_photos");
  const fs::path out = dir.path / "cap";
  const Result r = run("make-scene " + out.string() + " --photos --surround 6 --views 2 --test-views 1 --size 24");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("pleno import"), std::string::npos) << r.out;
  // Photos only: nothing a loader would take for a dataset, so the folder imports.
  EXPECT_FALSE(fs::exists(out / "transforms_train.json"));
  EXPECT_FALSE(fs::exists(out / "images" / "transforms.json"));
  for (const char* f : {"images/0001.jpg", "images/0002.jpg", "images/0003.jpg"}) {
    ASSERT_TRUE(fs::is_regular_file(out / f)) << f;
    const pleno::ImageU8 img = pleno::read_image_u8((out / f).string());
    EXPECT_EQ(img.width, 24);
    EXPECT_EQ(img.channels, 3);  // opaque, as a photo
  }
  EXPECT_FALSE(fs::exists(out / "images" / "0004.jpg"));
  // The true cameras: the built-in scene's train views, then its test view, by photo name.
  const auto poses = pleno::read_transforms_poses((out / "reference_transforms.json").string());
  ASSERT_EQ(poses.size(), 3u);
  pleno::BuiltinSceneOptions so;
  so.train_views = 2;
  so.test_views = 1;
  so.size = 24;
  so.surround = 6;
  const pleno::Dataset truth = pleno::make_builtin_scene(so);
  EXPECT_EQ(poses[0].first, "0001");
  EXPECT_TRUE(poses[1].second.isApprox(truth.train[1].c2w, 1e-9));
  EXPECT_TRUE(poses[2].second.isApprox(truth.test[0].c2w, 1e-9));
  // A surround the cameras would stand outside of is a runtime error naming it.
  const Result bad = run("make-scene " + (dir.path / "bad").string() + " --photos --surround 3 --size 24");
  EXPECT_EQ(bad.code, 1) << bad.out;
  EXPECT_NE(bad.out.find("surround"), std::string::npos) << bad.out;
}

TEST(MakeSceneCli, UsageErrorsExitTwo) {
  TempDir dir("make_scene_usage");
  const std::string out = (dir.path / "x").string();
  for (const std::string& args : {std::string("make-scene"), "make-scene " + out + " --views 0",
                                  "make-scene " + out + " --size abc", "make-scene " + out + " --size 2",
                                  "make-scene " + out + " --test-views -1", "make-scene " + out + " --bogus"}) {
    const Result r = run(args);
    EXPECT_EQ(r.code, 2) << args << ": " << r.out;
  }
  EXPECT_FALSE(fs::exists(dir.path / "x"));
}

TEST(MakeSceneCli, UnwritableOutputIsRuntimeError) {
  TempDir dir("make_scene_file");
  fs::create_directories(dir.path);
  std::ofstream(dir.path / "file") << "not a folder";
  const Result r = run("make-scene " + (dir.path / "file" / "scene").string() + " --views 1 --test-views 0 --size 8");
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("error"), std::string::npos) << r.out;
}

TEST(MakeSceneCli, HelpNamesTheOptions) {
  const Result r = run("make-scene --help");
  EXPECT_EQ(r.code, 0);
  for (const char* o : {"OUT_DIR", "--views", "--test-views", "--size"})
    EXPECT_NE(r.out.find(o), std::string::npos) << o;
}

}  // namespace
