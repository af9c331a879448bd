// The Blender / NeRF-synthetic writer and loader, and load_dataset's dispatch.
#include <gtest/gtest.h>

#include "tests/temp_dir.h"
#include <unistd.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "core/data/builtin_scene.h"
#include "core/data/dataset_blender.h"
#include "core/data/dataset_io.h"
#include "core/util/error.h"
#include "core/image/image_io.h"

namespace fs = std::filesystem;
using json = nlohmann::json;

namespace pleno {
namespace {

using pleno::test::TempDir;

void write_text(const fs::path& p, const std::string& text) {
  fs::create_directories(p.parent_path());
  std::ofstream(p) << text;
}

Dataset small_scene(int train = 6, int test = 3, int size = 32) {
  BuiltinSceneOptions o;
  o.train_views = train;
  o.test_views = test;
  o.size = size;
  o.supersample = 2;
  return make_builtin_scene(o);
}

void expect_same_views(const std::vector<View>& a, const std::vector<View>& b) {
  ASSERT_EQ(a.size(), b.size());
  for (size_t i = 0; i < a.size(); ++i) {
    SCOPED_TRACE(a[i].name);
    EXPECT_EQ(a[i].name, b[i].name);
    EXPECT_LT((a[i].c2w - b[i].c2w).cwiseAbs().maxCoeff(), 1e-6);
    EXPECT_EQ(a[i].intrinsics.width, b[i].intrinsics.width);
    EXPECT_EQ(a[i].intrinsics.height, b[i].intrinsics.height);
    EXPECT_NEAR(a[i].intrinsics.fx, b[i].intrinsics.fx, 1e-9 * a[i].intrinsics.fx);
    EXPECT_NEAR(a[i].intrinsics.fy, b[i].intrinsics.fy, 1e-9 * a[i].intrinsics.fy);
    EXPECT_NEAR(a[i].intrinsics.cx, b[i].intrinsics.cx, 1e-9);
    EXPECT_NEAR(a[i].intrinsics.cy, b[i].intrinsics.cy, 1e-9);
    EXPECT_EQ(a[i].image_u8.channels, b[i].image_u8.channels);
    EXPECT_EQ(a[i].image_u8.data, b[i].image_u8.data);
    ASSERT_EQ(a[i].depth.size(), b[i].depth.size());
    EXPECT_EQ(std::memcmp(a[i].depth.data(), b[i].depth.data(), a[i].depth.size() * sizeof(float)), 0);
  }
}

TEST(BlenderDataset, BuiltinSceneRoundTrip) {
  TempDir dir("roundtrip");
  const Dataset ds = small_scene();
  write_blender_dataset(ds, dir.str());
  EXPECT_TRUE(fs::exists(dir.path / "transforms_train.json"));
  EXPECT_TRUE(fs::exists(dir.path / "transforms_test.json"));
  EXPECT_FALSE(fs::exists(dir.path / "transforms_val.json"));
  EXPECT_TRUE(fs::exists(dir.path / "train" / "r_5.png"));
  EXPECT_TRUE(fs::exists(dir.path / "test" / "r_2_depth.exr"));

  // The JSON is in the original layout: extension-less file_path, camera_angle_x.
  const json doc = json::parse(std::ifstream(dir.path / "transforms_train.json"));
  EXPECT_NEAR(doc["camera_angle_x"].get<double>(), kBuiltinCameraAngleX, 1e-12);
  EXPECT_EQ(doc["frames"][0]["file_path"], "./train/r_0");
  EXPECT_EQ(doc["frames"][0]["depth_file_path"], "./train/r_0_depth.exr");
  EXPECT_EQ(doc["frames"][0]["transform_matrix"].size(), 4u);

  // The depth EXR has exactly one channel, Z, with +inf for misses.
  const ExrImage exr = read_exr((dir.path / "train" / "r_0_depth.exr").string());
  ASSERT_EQ(exr.names.size(), 1u);
  EXPECT_EQ(exr.names[0], "Z");
  EXPECT_TRUE(std::isinf(exr.planes[0][0]));

  const Dataset back = load_blender_dataset(dir.str());
  EXPECT_EQ(back.source, dir.str());
  EXPECT_TRUE(back.val.empty());
  expect_same_views(ds.train, back.train);
  expect_same_views(ds.test, back.test);
  EXPECT_EQ(back.aabb.min(), ds.aabb.min());
  EXPECT_EQ(back.aabb.max(), ds.aabb.max());
}

TEST(BlenderDataset, FloatImagesAndExplicitIntrinsicsRoundTrip) {
  TempDir dir("float");
  Dataset ds = small_scene(2, 0, 16);
  for (View& v : ds.train) {
    v.image_f = to_float(v.image_u8);
    v.image_u8 = {};
  }
  ds.train[1].intrinsics.fy *= 1.1;
  ds.train[1].intrinsics.cx += 0.25;
  ds.val.push_back(ds.train[0]);
  write_blender_dataset(ds, dir.str());
  EXPECT_FALSE(fs::exists(dir.path / "transforms_test.json"));
  const Dataset back = load_blender_dataset(dir.str());
  ASSERT_EQ(back.train.size(), 2u);
  ASSERT_EQ(back.val.size(), 1u);
  EXPECT_TRUE(back.test.empty());
  for (size_t i = 0; i < 2; ++i) {
    const View& a = ds.train[i];
    const View& b = back.train[i];
    ASSERT_TRUE(b.image_u8.empty()) << "16-bit PNGs load as float";
    ASSERT_EQ(b.image_f.data.size(), a.image_f.data.size());
    for (size_t j = 0; j < a.image_f.data.size(); ++j)
      ASSERT_NEAR(a.image_f.data[j], b.image_f.data[j], 0.5 / 65535 + 1e-7);
    EXPECT_NEAR(a.intrinsics.fy, b.intrinsics.fy, 1e-9 * a.intrinsics.fy);
    EXPECT_NEAR(a.intrinsics.cx, b.intrinsics.cx, 1e-12);
  }
}

TEST(DatasetIo, LoadDatasetDispatch) {
  const Dataset b = load_dataset("builtin:default?size=16&views=3&test_views=1&supersample=1");
  EXPECT_EQ(b.train.size(), 3u);
  EXPECT_EQ(b.test.size(), 1u);
  EXPECT_EQ(b.train[0].width(), 16);
  DatasetOptions half;
  half.downscale = 2;
  const Dataset h = load_dataset("builtin:default?size=32&views=1&test_views=0", half);
  EXPECT_EQ(h.train[0].width(), 16);

  TempDir dir("dispatch");
  write_blender_dataset(small_scene(2, 1, 16), dir.str());
  EXPECT_EQ(load_dataset(dir.str()).train.size(), 2u);
  EXPECT_EQ(load_dataset((dir.path / "transforms_train.json").string()).test.size(), 1u);

  for (const std::string bad :
       {"builtin:nope", "builtin:default?foo=1", "builtin:default?size=x", "/no/such/folder", ""}) {
    try {
      load_dataset(bad);
      ADD_FAILURE() << "accepted " << bad;
    } catch (const Error& e) {
      const std::string m = e.what();
      EXPECT_TRUE(m.find("builtin:default") != std::string::npos) << m;
    }
  }
  try {
    load_dataset(dir.path.parent_path().string());  // a folder that is not a dataset
    ADD_FAILURE();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("transforms_train.json"), std::string::npos) << e.what();
  }
}

TEST(DatasetIo, DownscaleKeepsGeometryAndAlphaDepthConsistency) {
  TempDir dir("downscale");
  const Dataset ds = small_scene(2, 1, 32);
  write_blender_dataset(ds, dir.str());
  DatasetOptions o;
  o.downscale = 3;  // 32 is not a multiple of 3: the 2-pixel remainder is dropped
  const Dataset s = load_blender_dataset(dir.str(), o);
  const View& v = s.train[1];
  EXPECT_EQ(v.width(), 10);
  EXPECT_NEAR(v.intrinsics.fx, ds.train[1].intrinsics.fx / 3, 1e-9);
  EXPECT_NEAR(v.intrinsics.cx, 16.0 / 3, 1e-12);
  ASSERT_EQ(v.depth.size(), 100u);
  for (int y = 0; y < 10; ++y)
    for (int x = 0; x < 10; ++x) EXPECT_EQ(v.image_u8.at(x, y, 3) > 0, std::isfinite(v.depth[y * 10 + x]));
  o.downscale = 0;
  EXPECT_THROW(load_blender_dataset(dir.str(), o), Error);
}

// ---- bad inputs: every error names the file and the field ----

class BlenderDatasetBadInput : public ::testing::Test {
 protected:
  void SetUp() override {
    m_dir.reset();  // SetUp() is also called mid-test to restore the valid baseline
    m_dir = std::make_unique<TempDir>(::testing::UnitTest::GetInstance()->current_test_info()->name());
    ImageU8 img(8, 8, 4, 200);
    write_png((m_dir->path / "train" / "a.png").string(), img);
    write_png((m_dir->path / "train" / "b.png").string(), img);
    const json m = {{1, 0, 0, 0}, {0, 1, 0, 0}, {0, 0, 1, 4}, {0, 0, 0, 1}};
    m_doc = {{"camera_angle_x", 0.7},
             {"frames",
              {{{"file_path", "./train/a"}, {"transform_matrix", m}},
               {{"file_path", "train/b.png"}, {"transform_matrix", m}}}}};
  }
  std::string json_path() const { return (m_dir->path / "transforms_train.json").string(); }
  void write_doc() const { write_text(json_path(), m_doc.dump()); }
  // Loads and returns the error message (empty if it loaded).
  std::string load_error() const {
    try {
      load_blender_dataset(m_dir->str());
    } catch (const Error& e) {
      return e.what();
    }
    return "";
  }
  void expect_error(const std::vector<std::string>& parts) const {
    const std::string m = load_error();
    ASSERT_FALSE(m.empty()) << "the bad dataset loaded";
    for (const std::string& p : parts) EXPECT_NE(m.find(p), std::string::npos) << "'" << p << "' not in: " << m;
  }
  std::unique_ptr<TempDir> m_dir;
  json m_doc;
};

TEST_F(BlenderDatasetBadInput, ValidBaselineLoads) {
  write_doc();
  const Dataset ds = load_blender_dataset(m_dir->str());
  ASSERT_EQ(ds.train.size(), 2u);
  EXPECT_EQ(ds.train[0].name, "train/a");
  EXPECT_EQ(ds.train[1].name, "train/b");
  EXPECT_NEAR(ds.train[0].intrinsics.fx, focal_from_fov(0.7, 8), 1e-12);
  EXPECT_TRUE(ds.test.empty());
}

TEST_F(BlenderDatasetBadInput, InvalidJson) {
  write_text(json_path(), "{\"camera_angle_x\": 0.7, \"frames\": [");
  expect_error({"transforms_train.json", "invalid JSON"});
}

TEST_F(BlenderDatasetBadInput, MissingOrEmptyFrames) {
  m_doc.erase("frames");
  write_doc();
  expect_error({"transforms_train.json", "frames", "missing"});
  m_doc["frames"] = json::array();
  write_doc();
  expect_error({"transforms_train.json", "frames", "empty"});
  m_doc["frames"] = 3;
  write_doc();
  expect_error({"transforms_train.json", "frames", "array"});
}

TEST_F(BlenderDatasetBadInput, MissingFilePathOrMatrix) {
  m_doc["frames"][1].erase("file_path");
  write_doc();
  expect_error({"transforms_train.json", "frames[1].file_path", "missing"});
  SetUp();
  m_doc["frames"][0].erase("transform_matrix");
  write_doc();
  expect_error({"transforms_train.json", "frames[0].transform_matrix", "missing"});
}

TEST_F(BlenderDatasetBadInput, BadMatrices) {
  const json good = m_doc["frames"][0]["transform_matrix"];
  m_doc["frames"][0]["transform_matrix"] = {{1, 0, 0, 0}, {0, 1, 0, 0}, {0, 0, 1, 4}};
  write_doc();
  expect_error({"transforms_train.json", "frames[0].transform_matrix", "4x4"});
  m_doc["frames"][0]["transform_matrix"] = good;
  m_doc["frames"][0]["transform_matrix"][3] = {0, 0, 1, 1};
  write_doc();
  expect_error({"frames[0].transform_matrix", "last row"});
  m_doc["frames"][0]["transform_matrix"] = good;
  m_doc["frames"][0]["transform_matrix"][1][2] = "x";
  write_doc();
  expect_error({"frames[0].transform_matrix", "[1][2]"});
  m_doc["frames"][0]["transform_matrix"] = good;
  m_doc["frames"][0]["transform_matrix"][0][0] = 2.0;
  write_doc();
  expect_error({"frames[0].transform_matrix", "rigid"});
  // JSON has no literal for infinity; an out-of-range number is how a file would carry one, and
  // the parser refuses it.
  m_doc["frames"][0]["transform_matrix"] = good;
  std::string text = m_doc.dump();
  const std::string needle = "[0,0,1,4]";
  text.replace(text.find(needle), needle.size(), "[0,0,1,1e999]");
  write_text(json_path(), text);
  expect_error({"transforms_train.json", "invalid JSON", "1e999"});
}

TEST_F(BlenderDatasetBadInput, PathsEscapingTheFolder) {
  m_doc["frames"][1]["file_path"] = "../outside/r_0";
  write_doc();
  expect_error({"transforms_train.json", "frames[1].file_path", "leaves the dataset folder"});
  m_doc["frames"][1]["file_path"] = "./train/../../x";
  write_doc();
  expect_error({"frames[1].file_path", "leaves the dataset folder"});
  m_doc["frames"][1]["file_path"] = "/etc/hostname";
  write_doc();
  expect_error({"frames[1].file_path", "absolute"});
  m_doc["frames"][1]["file_path"] = "./train/b";
  m_doc["frames"][1]["depth_file_path"] = "../d.exr";
  write_doc();
  expect_error({"frames[1].depth_file_path", "leaves the dataset folder"});
}

TEST_F(BlenderDatasetBadInput, MissingOrUndecodableImages) {
  m_doc["frames"][0]["file_path"] = "./train/nope";
  write_doc();
  expect_error({"transforms_train.json", "frames[0].file_path", "not found", "nope.png"});
  SetUp();
  write_text(m_dir->path / "train" / "b.png", "this is not a PNG");
  write_doc();
  expect_error({"b.png"});
}

TEST_F(BlenderDatasetBadInput, SizeMismatchWithinSplit) {
  write_png((m_dir->path / "train" / "b.png").string(), ImageU8(9, 8, 4, 10));
  write_doc();
  expect_error({"b.png", "size", "9x8", "8x8", "a.png"});
}

TEST_F(BlenderDatasetBadInput, CameraKeys) {
  m_doc.erase("camera_angle_x");
  write_doc();
  expect_error({"transforms_train.json", "camera_angle_x", "missing"});
  m_doc["camera_angle_x"] = 4.0;
  write_doc();
  expect_error({"camera_angle_x", "(0, pi)"});
  m_doc["camera_angle_x"] = "wide";
  write_doc();
  expect_error({"camera_angle_x", "expected a number"});
  m_doc["camera_angle_x"] = 0.7;
  m_doc["w"] = 16;
  write_doc();
  expect_error({"transforms_train.json", "w", "8x8"});
}

TEST_F(BlenderDatasetBadInput, BadDepthFiles) {
  m_doc["frames"][0]["depth_file_path"] = "./train/a_depth.exr";
  write_doc();
  expect_error({"frames[0].depth_file_path", "not found"});
  ExrImage exr;
  exr.width = 4;
  exr.height = 4;
  exr.names = {"Z"};
  exr.planes = {std::vector<float>(16, 2.0f)};
  write_exr((m_dir->path / "train" / "a_depth.exr").string(), exr);
  expect_error({"a_depth.exr", "size", "4x4"});
  exr.names = {"R"};
  write_exr((m_dir->path / "train" / "a_depth.exr").string(), exr);
  expect_error({"a_depth.exr", "Z"});
}

TEST(BlenderDataset, LoadsLegoHalf) {
  const fs::path lego = fs::path(PLENO_SHARED_DATA_DIR) / "lego_half";
  if (!fs::exists(lego / "transforms_train.json"))
    GTEST_SKIP() << "NeRF-synthetic lego_half not found at " << lego << "; skipping the real-data check";
  const Dataset ds = load_dataset(lego.string());
  ASSERT_EQ(ds.train.size(), 100u);
  ASSERT_EQ(ds.test.size(), 200u);
  EXPECT_EQ(ds.val.size(), 100u);
  const double fx = focal_from_fov(0.6911112070083618, 400);
  for (const auto* split : {&ds.train, &ds.val, &ds.test}) {
    for (const View& v : *split) {
      ASSERT_EQ(v.width(), 400);
      ASSERT_EQ(v.height(), 400);
      ASSERT_EQ(v.channels(), 4);
      ASSERT_FALSE(v.image_u8.empty());
      EXPECT_NEAR(v.intrinsics.fx, fx, 1e-6);
      EXPECT_NEAR(v.intrinsics.fy, fx, 1e-6);
      EXPECT_EQ(v.intrinsics.cx, 200.0);
      EXPECT_NEAR(Eigen::Vector3d(v.c2w.col(3)).norm(), 4.03, 0.05);
      EXPECT_TRUE(v.depth.empty());
    }
  }
  EXPECT_EQ(ds.train[0].name, "train/r_0");
  EXPECT_EQ(ds.test[199].name, "test/r_199");
  // The background is transparent, the object opaque.
  const View& v = ds.test[0];
  EXPECT_EQ(v.image_u8.at(0, 0, 3), 0);
  EXPECT_EQ(v.image_u8.at(200, 200, 3), 255);
}

}  // namespace
}  // namespace pleno
