// instant-ngp / nerfstudio transforms.json and COLMAP (text and binary) loaders, on fixtures
// generated here; dataset options (hold-out, memory budget, downscale, background).
#include <gtest/gtest.h>

#include "tests/temp_dir.h"
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "core/data/dataset_colmap.h"
#include "core/data/dataset_common.h"
#include "core/data/dataset_io.h"
#include "core/data/dataset_transforms.h"
#include "core/util/error.h"
#include "core/image/image_io.h"
#include "core/util/log.h"

namespace fs = std::filesystem;
using json = nlohmann::json;

namespace pleno {
namespace {

using pleno::test::TempDir;

std::string test_name() {
  return ::testing::UnitTest::GetInstance()->current_test_info()->name();
}

void write_text(const fs::path& p, const std::string& text) {
  fs::create_directories(p.parent_path());
  std::ofstream(p, std::ios::binary) << text;
}

void write_bytes(const fs::path& p, const std::vector<uint8_t>& b) {
  fs::create_directories(p.parent_path());
  std::ofstream(p, std::ios::binary).write(reinterpret_cast<const char*>(b.data()), std::streamsize(b.size()));
}

// A small image whose pixels tell views apart.
void write_test_png(const fs::path& p, int w, int h, int seed, int channels = 3) {
  ImageU8 img(w, h, channels);
  for (size_t i = 0; i < img.data.size(); ++i) img.data[i] = uint8_t((i * 7 + seed * 31) & 0xff);
  write_png(p.string(), img);
}

// OpenGL camera-to-world looking from `eye` at `target` with world `up`.
Pose look_at(const Eigen::Vector3d& eye, const Eigen::Vector3d& target, const Eigen::Vector3d& up) {
  const Eigen::Vector3d back = (eye - target).normalized();  // OpenGL +z points away from the view
  const Eigen::Vector3d right = up.cross(back).normalized();
  const Eigen::Vector3d cam_up = back.cross(right);
  Pose p;
  p.col(0) = right;
  p.col(1) = cam_up;
  p.col(2) = back;
  p.col(3) = eye;
  return p;
}

// n cameras on a ring (with some height variation) of radius r around centre, looking at it.
std::vector<Pose> ring_poses(int n, const Eigen::Vector3d& centre, double r, const Eigen::Vector3d& up) {
  const Eigen::Vector3d u = up.normalized();
  const Eigen::Vector3d a = u.unitOrthogonal(), b = u.cross(a);
  std::vector<Pose> out;
  for (int i = 0; i < n; ++i) {
    const double phi = 2 * M_PI * i / n, elev = 0.3 + 0.2 * std::sin(3.0 * i);
    const Eigen::Vector3d dir = std::cos(elev) * (std::cos(phi) * a + std::sin(phi) * b) + std::sin(elev) * u;
    out.push_back(look_at(centre + r * dir, centre, u));
  }
  return out;
}

json pose_json(const Pose& p) {
  json m = json::array();
  for (int r = 0; r < 3; ++r) m.push_back({p(r, 0), p(r, 1), p(r, 2), p(r, 3)});
  m.push_back({0.0, 0.0, 0.0, 1.0});
  return m;
}

std::string load_error(const std::string& spec, const DatasetOptions& o = {}) {
  try {
    load_dataset(spec, o);
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

void expect_error(const std::string& spec, const std::vector<std::string>& parts, const DatasetOptions& o = {}) {
  const std::string m = load_error(spec, o);
  ASSERT_FALSE(m.empty()) << "the bad dataset loaded: " << spec;
  for (const std::string& p : parts) EXPECT_NE(m.find(p), std::string::npos) << "'" << p << "' not in: " << m;
}

// ---- instant-ngp ----

class NgpDataset : public ::testing::Test {
 protected:
  void SetUp() override {
    m_dir = std::make_unique<TempDir>(test_name());
    m_poses = ring_poses(10, Eigen::Vector3d(0, 0, 0), 4.0, Eigen::Vector3d::UnitZ());
    m_doc = {{"fl_x", 20.0}, {"fl_y", 21.0}, {"cx", 7.5},   {"cy", 6.0},    {"w", 16},        {"h", 12},
             {"k1", 0.05},   {"k2", -0.01},  {"p1", 0.001}, {"p2", -0.002}, {"aabb_scale", 4}};
    for (int i = 0; i < 10; ++i) {
      const std::string name = "images/" + std::to_string(i) + ".png";
      write_test_png(m_dir->path / name, 16, 12, i);
      m_doc["frames"].push_back({{"file_path", name}, {"transform_matrix", pose_json(m_poses[size_t(i)])}});
    }
  }
  std::string dir() const { return m_dir->path.string(); }
  void write_doc() const { write_text(m_dir->path / "transforms.json", m_doc.dump()); }
  std::unique_ptr<TempDir> m_dir;
  std::vector<Pose> m_poses;
  json m_doc;
};

TEST_F(NgpDataset, LoadsIntrinsicsDistortionPosesAndHoldOut) {
  write_doc();
  const Dataset ds = load_dataset(dir());
  ASSERT_EQ(ds.train.size(), 8u);  // frames 0 and 8 are held out
  ASSERT_EQ(ds.test.size(), 2u);
  EXPECT_EQ(ds.test[0].name, "images/0");
  EXPECT_EQ(ds.test[1].name, "images/8");
  EXPECT_EQ(ds.train[0].name, "images/1");
  const Intrinsics& k = ds.train[0].intrinsics;
  EXPECT_EQ(k.width, 16);
  EXPECT_EQ(k.height, 12);
  EXPECT_EQ(k.fx, 20.0);
  EXPECT_EQ(k.fy, 21.0);
  EXPECT_EQ(k.cx, 7.5);
  EXPECT_EQ(k.cy, 6.0);
  EXPECT_EQ(k.model, CameraModel::kOpenCV);
  EXPECT_EQ(k.distortion.k1, 0.05);
  EXPECT_EQ(k.distortion.k2, -0.01);
  EXPECT_EQ(k.distortion.p1, 0.001);
  EXPECT_EQ(k.distortion.p2, -0.002);
  // Poses as given (no normalisation for instant-ngp).
  EXPECT_LT((ds.train[0].c2w - m_poses[1]).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LT((ds.test[1].c2w - m_poses[8]).cwiseAbs().maxCoeff(), 1e-12);
  // aabb_scale 4 with default scale 0.33 and offset 0.5: [(0.5 - 2 - 0.5) / 0.33, (0.5 + 2 - 0.5) / 0.33].
  EXPECT_NEAR(ds.aabb.min().x(), -2.0 / 0.33, 1e-9);
  EXPECT_NEAR(ds.aabb.max().z(), 2.0 / 0.33, 1e-9);
  EXPECT_EQ(ds.train[0].image_u8.channels, 3);
  EXPECT_TRUE(ds.train[0].image_f.empty());
}

TEST_F(NgpDataset, SceneBoxKeys) {
  m_doc.erase("aabb_scale");
  write_doc();
  Dataset ds = load_dataset(dir());
  EXPECT_NEAR(ds.aabb.min().y(), -0.5 / 0.33, 1e-9);  // lego-like defaults: [-1.515, 1.515]^3
  EXPECT_NEAR(ds.aabb.max().y(), 0.5 / 0.33, 1e-9);
  m_doc["scale"] = 0.5;
  m_doc["offset"] = {0.5, 0.25, 0.0};
  m_doc["aabb_scale"] = 2;
  write_doc();
  ds = load_dataset(dir());
  // ngp box [-0.5, 1.5]^3 -> nerf (q - offset) / scale.
  EXPECT_NEAR(ds.aabb.min().x(), -2.0, 1e-12);
  EXPECT_NEAR(ds.aabb.max().x(), 2.0, 1e-12);
  EXPECT_NEAR(ds.aabb.min().y(), -1.5, 1e-12);
  EXPECT_NEAR(ds.aabb.max().z(), 3.0, 1e-12);
  // "aabb" replaces scale/offset: its centre maps to 0.5, its longest side to 1.
  m_doc["aabb"] = {{-1.0, 0.0, 2.0}, {3.0, 1.0, 3.0}};
  m_doc["aabb_scale"] = 1;
  write_doc();
  ds = load_dataset(dir());
  EXPECT_NEAR(ds.aabb.min().x(), -1.0, 1e-12);
  EXPECT_NEAR(ds.aabb.max().x(), 3.0, 1e-12);
  EXPECT_NEAR(ds.aabb.min().y(), 0.5 - 2.0, 1e-12);
  EXPECT_NEAR(ds.aabb.max().z(), 2.5 + 2.0, 1e-12);
  DatasetOptions o;
  o.aabb_scale = 2;  // the option overrides the file
  ds = load_dataset(dir(), o);
  EXPECT_NEAR(ds.aabb.max().x(), 1.0 + 4.0, 1e-12);
}

TEST_F(NgpDataset, PerFrameIntrinsicsAndSizesFisheyeAndJsonPath) {
  m_doc.erase("w");
  m_doc.erase("h");
  write_test_png(m_dir->path / "images/3.png", 20, 10, 3, 4);
  m_doc["frames"][3]["fl_x"] = 30.0;
  m_doc["frames"][3]["w"] = 20;
  m_doc["frames"][3]["cx"] = 10.0;
  m_doc["frames"][3]["k1"] = 0.2;
  m_doc["is_fisheye"] = true;
  m_doc["frames"][5]["file_path"] = "images/5";  // extension omitted
  write_text(m_dir->path / "scene.json", m_doc.dump());
  DatasetOptions o;
  o.holdout_every = 0;
  const Dataset ds = load_dataset((m_dir->path / "scene.json").string(), o);
  ASSERT_EQ(ds.train.size(), 10u);
  EXPECT_TRUE(ds.test.empty());
  const Intrinsics& k = ds.train[3].intrinsics;
  EXPECT_EQ(k.width, 20);
  EXPECT_EQ(k.height, 10);
  EXPECT_EQ(k.fx, 30.0);
  EXPECT_EQ(k.fy, 21.0);
  EXPECT_EQ(k.cx, 10.0);
  EXPECT_EQ(k.model, CameraModel::kFisheye);
  EXPECT_EQ(k.distortion.k1, 0.2);
  EXPECT_EQ(ds.train[3].channels(), 4);
  EXPECT_EQ(ds.train[0].intrinsics.distortion.k1, 0.05);
  EXPECT_EQ(ds.train[5].name, "images/5");
}

TEST_F(NgpDataset, BadInput) {
  const std::string f = "transforms.json";
  write_text(m_dir->path / f, "{\"frames\": [");
  expect_error(dir(), {f, "invalid JSON"});
  json bad = m_doc;
  bad.erase("frames");
  write_text(m_dir->path / f, bad.dump());
  expect_error(dir(), {f, "frames", "missing"});
  bad["frames"] = json::array();
  write_text(m_dir->path / f, bad.dump());
  expect_error(dir(), {f, "frames", "empty"});
  bad = m_doc;
  bad["frames"][2].erase("file_path");
  write_text(m_dir->path / f, bad.dump());
  expect_error(dir(), {f, "frames[2].file_path", "missing"});
  bad = m_doc;
  bad["frames"][2].erase("transform_matrix");
  write_text(m_dir->path / f, bad.dump());
  expect_error(dir(), {f, "frames[2].transform_matrix", "missing"});
  bad = m_doc;
  bad["frames"][1]["transform_matrix"][0][0] = -1.0;  // a reflection
  write_text(m_dir->path / f, bad.dump());
  expect_error(dir(), {f, "frames[1].transform_matrix", "rigid"});
  bad = m_doc;
  bad["frames"][1]["transform_matrix"].erase(3);
  write_text(m_dir->path / f, bad.dump());
  expect_error(dir(), {f, "frames[1].transform_matrix", "4x4"});
  bad = m_doc;
  bad["frames"][4]["file_path"] = "../escape.png";
  write_text(m_dir->path / f, bad.dump());
  expect_error(dir(), {f, "frames[4].file_path", "leaves the dataset folder"});
  bad["frames"][4]["file_path"] = "/etc/passwd";
  write_text(m_dir->path / f, bad.dump());
  expect_error(dir(), {f, "frames[4].file_path", "absolute"});
  bad = m_doc;
  bad["fl_x"] = -3.0;
  write_text(m_dir->path / f, bad.dump());
  expect_error(dir(), {f, "fl_x", "positive focal length"});
  bad = m_doc;
  bad["frames"][0]["k1"] = "big";
  write_text(m_dir->path / f, bad.dump());
  expect_error(dir(), {f, "frames[0].k1", "expected a number"});
  bad = m_doc;
  bad["w"] = 17;
  write_text(m_dir->path / f, bad.dump());
  expect_error(dir(), {f, "w", "16x12"});
  bad = m_doc;
  bad["aabb_scale"] = 0;
  write_text(m_dir->path / f, bad.dump());
  expect_error(dir(), {f, "aabb_scale", "positive"});
  // Missing, empty, truncated and undecodable images.
  write_doc();
  fs::remove(m_dir->path / "images/6.png");
  expect_error(dir(), {f, "frames[6].file_path", "not found", "6.png", "1 of the 10 frames", "--skip-missing"});
  DatasetOptions skip;
  skip.skip_missing_images = true;
  EXPECT_EQ(load_dataset(dir(), skip).train.size() + load_dataset(dir(), skip).test.size(), 9u);  // skipped, warned
  bad = m_doc;
  for (auto& fr : bad["frames"]) fr["file_path"] = "images/gone.png";
  write_text(m_dir->path / f, bad.dump());
  expect_error(dir(), {f, "frames", "none of the 10 frames' images exists"}, skip);
  write_doc();
  write_text(m_dir->path / "images/6.png", "");
  expect_error(dir(), {"6.png"});
  write_text(m_dir->path / "images/6.png", "not an image at all");
  expect_error(dir(), {"6.png"});
  {
    write_test_png(m_dir->path / "images/6.png", 16, 12, 6);
    std::vector<uint8_t> png;
    std::ifstream in(m_dir->path / "images/6.png", std::ios::binary);
    png.assign(std::istreambuf_iterator<char>(in), {});
    png.resize(png.size() / 2);
    write_bytes(m_dir->path / "images/6.png", png);
    expect_error(dir(), {"6.png"});
  }
}

// ---- nerfstudio ----

TEST(NerfstudioDataset, CameraModelsAppliedTransformAndNormalisation) {
  TempDir tmp(test_name());
  const std::vector<Pose> poses = ring_poses(9, Eigen::Vector3d(10, -3, 2), 0.7, Eigen::Vector3d(0, 1, 1));
  json doc = {{"camera_model", "OPENCV_FISHEYE"},
              {"fl_x", 12.0},
              {"fl_y", 12.5},
              {"cx", 8.0},
              {"cy", 6.5},
              {"w", 16},
              {"h", 12},
              {"k1", 0.01},
              {"k2", 0.002},
              {"k3", -0.001},
              {"k4", 0.0005},
              {"applied_transform", {{0, 1, 0, 0}, {1, 0, 0, 0}, {0, 0, -1, 0}}}};
  for (int i = 0; i < 9; ++i) {
    const std::string name = "images/frame_" + std::to_string(i) + ".png";
    write_test_png(tmp.path / name, 16, 12, i);
    doc["frames"].push_back({{"file_path", name}, {"transform_matrix", pose_json(poses[size_t(i)])}});
  }
  doc["frames"][2]["fl_x"] = 14.0;
  write_text(tmp.path / "transforms.json", doc.dump());
  EXPECT_EQ(detect_transforms_flavour(doc), TransformsFlavour::kNerfstudio);
  DatasetOptions o;
  o.holdout_every = 0;
  const Dataset ds = load_dataset(tmp.path.string(), o);
  ASSERT_EQ(ds.train.size(), 9u);
  const Intrinsics& k = ds.train[0].intrinsics;
  EXPECT_EQ(k.model, CameraModel::kFisheye);
  EXPECT_EQ(k.distortion.k3, -0.001);
  EXPECT_EQ(k.distortion.k4, 0.0005);
  EXPECT_EQ(ds.train[2].intrinsics.fx, 14.0);
  // Normalised: mean camera distance 4 from the point the cameras look at (the origin), relative
  // rotations kept, mean up along +z, box = default ngp box x kCaptureDefaultAabbScale.
  double mean = 0;
  Eigen::Vector3d up = Eigen::Vector3d::Zero();
  for (const View& v : ds.train) {
    mean += v.c2w.col(3).norm();
    up += v.c2w.col(1);
    const Eigen::Vector3d d = -v.c2w.col(2);
    EXPECT_LT((v.c2w.col(3) - v.c2w.col(3).dot(d) * d).norm(), 1e-6) << "optical axis misses the centre";
  }
  EXPECT_NEAR(mean / 9, kCaptureCameraRadius, 1e-9);
  EXPECT_GT(up.normalized().z(), 1 - 1e-9);
  for (size_t i = 1; i < 9; ++i) {
    const Eigen::Matrix3d rel_in = poses[0].leftCols<3>().transpose() * poses[i].leftCols<3>();
    const Eigen::Matrix3d rel_out = ds.train[0].c2w.leftCols<3>().transpose() * ds.train[i].c2w.leftCols<3>();
    EXPECT_LT((rel_in - rel_out).cwiseAbs().maxCoeff(), 1e-9);
  }
  EXPECT_NEAR(ds.aabb.max().x(), 0.5 / 0.33 * kCaptureDefaultAabbScale, 1e-9);

  // PINHOLE without distortion keys; then rejections.
  doc["camera_model"] = "PINHOLE";
  for (const char* key : {"k1", "k2", "k3", "k4"}) doc.erase(key);
  write_text(tmp.path / "transforms.json", doc.dump());
  EXPECT_EQ(load_dataset(tmp.path.string()).train[0].intrinsics.model, CameraModel::kPinhole);
  doc["k1"] = 0.1;
  write_text(tmp.path / "transforms.json", doc.dump());
  expect_error(tmp.path.string(), {"transforms.json", "camera_model", "PINHOLE", "OPENCV"});
  doc["camera_model"] = "EQUIRECTANGULAR";
  write_text(tmp.path / "transforms.json", doc.dump());
  expect_error(tmp.path.string(), {"transforms.json", "camera_model", "EQUIRECTANGULAR", "expected PINHOLE"});
  doc["camera_model"] = "OPENCV";
  doc["applied_transform"] = {{1, 0}, {0, 1}};
  write_text(tmp.path / "transforms.json", doc.dump());
  expect_error(tmp.path.string(), {"transforms.json", "applied_transform", "expected"});
  doc.erase("applied_transform");
  doc["camera_model"] = "OPENCV";
  write_text(tmp.path / "transforms.json", doc.dump());
  EXPECT_EQ(load_dataset(tmp.path.string()).train[0].intrinsics.model, CameraModel::kOpenCV);
}

// ---- COLMAP ----

// A small COLMAP writer (the documented text and binary layouts), for fixtures.
struct ColmapFixture {
  std::vector<ColmapCamera> cameras;
  std::vector<ColmapImage> images;

  void write_text_model(const fs::path& dir) const {
    std::string c = "# Camera list with one line of data per camera:\n#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n";
    for (const ColmapCamera& cam : cameras) {
      c += std::to_string(cam.id) + " " + colmap_model_name(cam.model) + " " + std::to_string(cam.width) + " " +
           std::to_string(cam.height);
      for (double p : cam.params) c += " " + strprintf("%.17g", p);
      c += "\n";
    }
    write_text(dir / "cameras.txt", c);
    std::string s = "# Image list with two lines of data per image:\n";
    for (const ColmapImage& im : images) {
      s += std::to_string(im.id);
      for (int i = 0; i < 4; ++i) s += strprintf(" %.17g", im.qvec[i]);
      for (int i = 0; i < 3; ++i) s += strprintf(" %.17g", im.tvec[i]);
      s += " " + std::to_string(im.camera_id) + " " + im.name + "\n";
      s += (im.id % 2 ? std::string("1.5 2.5 -1 3.0 4.0 7\n") : std::string("\n"));
    }
    write_text(dir / "images.txt", s);
  }

  template <class T>
  static void put(std::vector<uint8_t>& b, T v) {
    const size_t n = b.size();
    b.resize(n + sizeof(T));
    std::memcpy(b.data() + n, &v, sizeof(T));
  }
  std::vector<uint8_t> cameras_bin() const {
    std::vector<uint8_t> b;
    put<uint64_t>(b, cameras.size());
    for (const ColmapCamera& cam : cameras) {
      put<uint32_t>(b, cam.id);
      put<int32_t>(b, int32_t(cam.model));
      put<uint64_t>(b, uint64_t(cam.width));
      put<uint64_t>(b, uint64_t(cam.height));
      for (double p : cam.params) put<double>(b, p);
    }
    return b;
  }
  std::vector<uint8_t> images_bin() const {
    std::vector<uint8_t> b;
    put<uint64_t>(b, images.size());
    for (const ColmapImage& im : images) {
      put<uint32_t>(b, im.id);
      for (int i = 0; i < 4; ++i) put<double>(b, im.qvec[i]);
      for (int i = 0; i < 3; ++i) put<double>(b, im.tvec[i]);
      put<uint32_t>(b, im.camera_id);
      b.insert(b.end(), im.name.begin(), im.name.end());
      b.push_back(0);
      const uint64_t points = im.id % 3;
      put<uint64_t>(b, points);
      for (uint64_t p = 0; p < points; ++p) {
        put<double>(b, 1.0 + p);
        put<double>(b, 2.0);
        put<int64_t>(b, int64_t(p) - 1);
      }
    }
    return b;
  }
  void write_binary_model(const fs::path& dir) const {
    write_bytes(dir / "cameras.bin", cameras_bin());
    write_bytes(dir / "images.bin", images_bin());
  }
};

// Ground truth: OpenGL c2w poses around (1, -2, 3), world "up" -y as COLMAP scenes often have,
// one camera per supported model.
struct ColmapScene {
  ColmapFixture fx;
  std::vector<Pose> c2w;  // by image, OpenGL
  std::vector<Intrinsics> intr;
  static constexpr int kImages = 12;

  ColmapScene() {
    const std::pair<ColmapModel, std::vector<double>> cams[] = {
        {ColmapModel::kSimplePinhole, {18, 8, 6}},
        {ColmapModel::kPinhole, {18, 19, 8.5, 5.5}},
        {ColmapModel::kSimpleRadial, {17, 8, 6, 0.03}},
        {ColmapModel::kRadial, {17, 8, 6, 0.03, -0.004}},
        {ColmapModel::kOpenCV, {18, 18.5, 7.5, 6.5, 0.02, -0.003, 0.001, -0.0005}},
        {ColmapModel::kOpenCVFisheye, {10, 10.5, 8, 6, 0.01, -0.002, 0.0003, -0.0001}},
    };
    for (int i = 0; i < 6; ++i) {
      ColmapCamera c;
      c.id = uint32_t(i + 1);
      c.model = cams[i].first;
      c.width = 16;
      c.height = 12;
      c.params = cams[i].second;
      fx.cameras.push_back(c);
    }
    c2w = ring_poses(kImages, Eigen::Vector3d(1, -2, 3), 2.5, Eigen::Vector3d(0, -1, 0));
    for (int i = 0; i < kImages; ++i) {
      const Pose cv = opencv_to_opengl(c2w[size_t(i)]);        // the same flip converts back
      const Eigen::Matrix3d r = cv.leftCols<3>().transpose();  // world -> camera
      const Eigen::Quaterniond q(r);
      ColmapImage im;
      im.id = uint32_t(100 + (i * 7) % kImages);                                     // ids not in name order
      im.qvec = Eigen::Vector4d(q.w(), q.x(), q.y(), q.z()) * (i % 2 ? -1.0 : 1.0);  // both signs
      im.tvec = -r * cv.col(3);
      im.camera_id = uint32_t(i % 6 + 1);
      im.name = strprintf("img_%02d.png", i);
      fx.images.push_back(im);
    }
    // File order differs from name order.
    std::swap(fx.images[0], fx.images[5]);
    std::swap(fx.images[3], fx.images[9]);
  }

  void write_images(const fs::path& image_dir) const {
    for (int i = 0; i < kImages; ++i) write_test_png(image_dir / strprintf("img_%02d.png", i), 16, 12, i);
  }
};

void expect_colmap_scene(const Dataset& ds, const ColmapScene& scene) {
  ASSERT_EQ(ds.train.size(), size_t(ColmapScene::kImages));
  const CaptureNormalisation n = compute_capture_normalisation(scene.c2w);
  EXPECT_TRUE(n.centre_from_axes);
  EXPECT_LT((n.centre - Eigen::Vector3d(1, -2, 3)).norm(), 1e-9);
  EXPECT_NEAR(n.scale, 4.0 / 2.5, 1e-9);
  for (int i = 0; i < ColmapScene::kImages; ++i) {
    const View& v = ds.train[size_t(i)];
    SCOPED_TRACE(v.name);
    EXPECT_EQ(v.name, strprintf("img_%02d", i));
    EXPECT_LT((v.c2w - n.apply(scene.c2w[size_t(i)])).cwiseAbs().maxCoeff(), 1e-9);
    EXPECT_NEAR(v.c2w.col(3).norm(), 4.0, 1e-9);  // all on one sphere around the centre
    EXPECT_EQ(v.width(), 16);
    EXPECT_EQ(v.height(), 12);
  }
  // Camera i uses COLMAP camera i % 6 + 1.
  const Intrinsics& sp = ds.train[0].intrinsics;
  EXPECT_EQ(sp.model, CameraModel::kPinhole);
  EXPECT_EQ(sp.fx, 18.0);
  EXPECT_EQ(sp.fy, 18.0);
  EXPECT_EQ(sp.cx, 8.0);
  const Intrinsics& ph = ds.train[1].intrinsics;
  EXPECT_EQ(ph.fy, 19.0);
  EXPECT_EQ(ph.cx, 8.5);
  EXPECT_EQ(ph.cy, 5.5);
  EXPECT_EQ(ds.train[2].intrinsics.model, CameraModel::kOpenCV);
  EXPECT_EQ(ds.train[2].intrinsics.distortion.k1, 0.03);
  EXPECT_EQ(ds.train[3].intrinsics.distortion.k2, -0.004);
  const Intrinsics& cv = ds.train[4].intrinsics;
  EXPECT_EQ(cv.model, CameraModel::kOpenCV);
  EXPECT_EQ(cv.fy, 18.5);
  EXPECT_EQ(cv.distortion.p1, 0.001);
  EXPECT_EQ(cv.distortion.p2, -0.0005);
  const Intrinsics& fe = ds.train[5].intrinsics;
  EXPECT_EQ(fe.model, CameraModel::kFisheye);
  EXPECT_EQ(fe.distortion.k3, 0.0003);
  EXPECT_EQ(fe.distortion.k4, -0.0001);
  EXPECT_NEAR(ds.aabb.max().x(), 0.5 / 0.33 * kCaptureDefaultAabbScale, 1e-9);
  // Pixels: the image named img_03 is the one written with seed 3.
  EXPECT_EQ(ds.train[3].image_u8.data[0], uint8_t((3 * 31) & 0xff));
}

TEST(ColmapDataset, TextAndBinaryRoundTrip) {
  TempDir tmp(test_name());
  const ColmapScene scene;
  const fs::path bin_root = tmp.path / "bin", txt_root = tmp.path / "txt";
  scene.fx.write_binary_model(bin_root / "sparse" / "0");
  scene.write_images(bin_root / "images");
  scene.fx.write_text_model(txt_root / "sparse");
  scene.write_images(txt_root / "images");
  DatasetOptions o;
  o.holdout_every = 0;
  ASSERT_TRUE(is_colmap_dataset(bin_root.string()));
  const Dataset b = load_dataset(bin_root.string(), o);
  const Dataset t = load_dataset(txt_root.string(), o);
  {
    SCOPED_TRACE("binary");
    expect_colmap_scene(b, scene);
  }
  {
    SCOPED_TRACE("text");
    expect_colmap_scene(t, scene);
  }
  // The model folder itself names the dataset (images found two levels up).
  const Dataset m = load_dataset((bin_root / "sparse" / "0").string(), o);
  EXPECT_EQ(m.train.size(), b.train.size());
  // Default hold-out: names 0 and 8 go to test.
  const Dataset h = load_dataset(bin_root.string());
  ASSERT_EQ(h.test.size(), 2u);
  EXPECT_EQ(h.test[1].name, "img_08");
  EXPECT_EQ(h.train.size(), 10u);
}

class ColmapBadInput : public ::testing::Test {
 protected:
  void SetUp() override {
    m_dir = std::make_unique<TempDir>(test_name());
    m_scene.write_images(m_dir->path / "images");
  }
  fs::path model() const { return m_dir->path / "sparse" / "0"; }
  std::string root() const { return m_dir->path.string(); }
  void write_bin(const ColmapFixture& f) const {
    fs::remove_all(model());
    f.write_binary_model(model());
  }
  void write_txt(const ColmapFixture& f) const {
    fs::remove_all(model());
    f.write_text_model(model());
  }
  std::unique_ptr<TempDir> m_dir;
  ColmapScene m_scene;
};

TEST_F(ColmapBadInput, TruncatedFiles) {
  std::vector<uint8_t> cams = m_scene.fx.cameras_bin(), ims = m_scene.fx.images_bin();
  fs::create_directories(model());
  write_bytes(model() / "cameras.bin", std::vector<uint8_t>(cams.begin(), cams.end() - 5));
  write_bytes(model() / "images.bin", ims);
  expect_error(root(), {"cameras.bin", "camera 6", "truncated"});
  write_bytes(model() / "cameras.bin", cams);
  write_bytes(model() / "images.bin", std::vector<uint8_t>(ims.begin(), ims.begin() + 100));
  expect_error(root(), {"images.bin", "truncated"});
  write_bytes(model() / "images.bin", std::vector<uint8_t>(ims.begin(), ims.begin() + 4));
  expect_error(root(), {"images.bin", "image count", "truncated"});
  // A count far larger than the file.
  std::vector<uint8_t> huge = cams;
  const uint64_t n = uint64_t(1) << 40;
  std::memcpy(huge.data(), &n, 8);
  write_bytes(model() / "cameras.bin", huge);
  write_bytes(model() / "images.bin", ims);
  expect_error(root(), {"cameras.bin", "camera count", "truncated or corrupt"});
  // Text: an image line cut short.
  write_txt(m_scene.fx);
  std::ifstream in(model() / "images.txt");
  std::string text((std::istreambuf_iterator<char>(in)), {});
  const size_t cut = text.find(" 3 img_");
  write_text(model() / "images.txt", text.substr(0, cut));
  expect_error(root(), {"images.txt", "line", "expected IMAGE_ID", "truncated"});
  write_txt(m_scene.fx);
  write_text(model() / "cameras.txt", "1 PINHOLE 16 12 18 19 8.5\n");
  expect_error(root(), {"cameras.txt", "line 1", "PINHOLE takes 4 parameters, got 3"});
}

TEST_F(ColmapBadInput, UnknownOrUnsupportedCameraModel) {
  ColmapFixture f = m_scene.fx;
  f.cameras[2].model = ColmapModel(99);
  write_bin(f);
  expect_error(root(), {"cameras.bin", "camera 3", "unknown camera model id 99", "OPENCV_FISHEYE"});
  write_txt(m_scene.fx);
  write_text(model() / "cameras.txt", "1 WEIRD_LENS 16 12 1 2 3\n");
  expect_error(root(), {"cameras.txt", "line 1", "unknown camera model \"WEIRD_LENS\"", "SIMPLE_PINHOLE"});
  f = m_scene.fx;
  f.cameras[0].model = ColmapModel::kFullOpenCV;
  f.cameras[0].params.assign(12, 0.0);
  f.cameras[0].params[0] = f.cameras[0].params[1] = 18;
  write_bin(f);
  expect_error(root(), {"cameras.bin", "camera 1", "FULL_OPENCV is not supported"});
}

TEST_F(ColmapBadInput, MissingCameraZeroQuaternionAndSizes) {
  ColmapFixture f = m_scene.fx;
  f.images[4].camera_id = 42;
  write_bin(f);
  expect_error(root(), {"images.bin", "image " + std::to_string(f.images[4].id), f.images[4].name, "camera id 42",
                        "cameras.bin"});
  f = m_scene.fx;
  f.images[2].qvec.setZero();
  write_txt(f);
  expect_error(root(), {"images.txt", f.images[2].name, "zero quaternion"});
  f = m_scene.fx;
  f.cameras[1].width = 20;  // images of camera 2 are 16x12
  write_bin(f);
  expect_error(root(), {"images.bin", "16x12", "camera 2 is 20x12"});
  f = m_scene.fx;
  f.images[0].name = "../outside.png";
  write_bin(f);
  expect_error(root(), {"images.bin", "leaves the dataset folder"});
  f = m_scene.fx;
  f.images[0].name = "nope.png";
  write_bin(f);
  expect_error(root(), {"images.bin", "nope.png", "not found"});
  f = m_scene.fx;
  f.cameras[0].params[0] = 0;
  write_bin(f);
  expect_error(root(), {"cameras.bin", "camera 1", "positive focal"});
  f = m_scene.fx;
  f.images[1].id = f.images[0].id;
  write_bin(f);
  expect_error(root(), {"images.bin", "duplicate image id"});
}

// ---- options ----

TEST(DatasetOptions, MemoryBudgetRefusesBeforeDecoding) {
  TempDir tmp(test_name());
  ColmapScene scene;
  scene.fx.write_binary_model(tmp.path / "sparse" / "0");
  scene.write_images(tmp.path / "images");
  DatasetOptions o;
  o.max_image_bytes = 12 * 16 * 12 * 3 - 1;  // one byte short of the 12 RGB 16x12 images
  expect_error(tmp.path.string(), {"images", "12 images need", "over the budget", "--downscale 2"}, o);
  o.downscale = 2;
  EXPECT_NO_THROW(load_dataset(tmp.path.string(), o));
  EXPECT_EQ(kept_image_bytes(ImageInfo{16, 12, 1, 8, ImageFormat::kPng}, 1), 16u * 12 * 3);
  EXPECT_EQ(kept_image_bytes(ImageInfo{16, 12, 4, 32, ImageFormat::kExr}, 2), 8u * 6 * 4 * 4);
}

TEST(DatasetOptions, DownscaleOfADistortedCameraScalesOnlyFocalAndCentre) {
  TempDir tmp(test_name());
  ColmapScene scene;
  scene.fx.write_text_model(tmp.path / "sparse" / "0");
  scene.write_images(tmp.path / "images");
  DatasetOptions o;
  o.holdout_every = 0;
  const Dataset full = load_dataset(tmp.path.string(), o);
  o.downscale = 2;
  const Dataset half = load_dataset(tmp.path.string(), o);
  for (int i : {4, 5}) {  // OPENCV and OPENCV_FISHEYE
    const Intrinsics& a = full.train[size_t(i)].intrinsics;
    const Intrinsics& b = half.train[size_t(i)].intrinsics;
    EXPECT_EQ(b.width, 8);
    EXPECT_EQ(b.height, 6);
    EXPECT_EQ(b.fx, a.fx / 2);
    EXPECT_EQ(b.fy, a.fy / 2);
    EXPECT_EQ(b.cx, a.cx / 2);
    EXPECT_EQ(b.cy, a.cy / 2);
    EXPECT_EQ(b.model, a.model);
    EXPECT_EQ(b.distortion.k1, a.distortion.k1);
    EXPECT_EQ(b.distortion.k2, a.distortion.k2);
    EXPECT_EQ(b.distortion.k3, a.distortion.k3);
    EXPECT_EQ(b.distortion.k4, a.distortion.k4);
    EXPECT_EQ(b.distortion.p1, a.distortion.p1);
    EXPECT_EQ(b.distortion.p2, a.distortion.p2);
    EXPECT_EQ(half.train[size_t(i)].image_u8.width, 8);
  }
}

TEST(DatasetOptions, HoldOutEveryEighthAndBackground) {
  Dataset ds;
  for (int i = 0; i < 17; ++i) {
    View v;
    v.name = std::to_string(i);
    ds.train.push_back(v);
  }
  hold_out_test_views(ds, 8);
  ASSERT_EQ(ds.test.size(), 3u);
  EXPECT_EQ(ds.test[0].name, "0");
  EXPECT_EQ(ds.test[1].name, "8");
  EXPECT_EQ(ds.test[2].name, "16");
  EXPECT_EQ(ds.train.size(), 14u);
  EXPECT_EQ(ds.train[7].name, "9");
  hold_out_test_views(ds, 8);  // a test split exists: no-op
  EXPECT_EQ(ds.test.size(), 3u);

  DatasetOptions o;
  o.background = Eigen::Vector3f(0, 0, 0);
  const Dataset b = load_dataset("builtin:default?size=8&views=2&test_views=1&supersample=1", o);
  EXPECT_EQ(b.background, Eigen::Vector3f(0, 0, 0));
}

TEST(DatasetIo, AcceptedFormsListedInErrors) {
  TempDir tmp(test_name());
  expect_error(tmp.path.string(), {"unrecognised dataset", "instant-ngp", "nerfstudio", "COLMAP", "sparse/0"});
}

// ---- real data ----

TEST(InstantNgpFox, Loads) {
  const fs::path fox = fs::path(PLENO_SHARED_DATA_DIR) / "fox";
  if (!fs::is_regular_file(fox / "transforms.json"))
    GTEST_SKIP() << "instant-ngp fox capture not found at " << fox << "; skipping the real-data check";
  // The capture lists 67 frames but ships 50 images: refused unless asked to skip them.
  try {
    load_dataset(fox.string());
    ADD_FAILURE() << "fox loaded although 17 of its images are missing";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("17 of the 67 frames"), std::string::npos) << e.what();
  }
  DatasetOptions skip;
  skip.skip_missing_images = true;
  const auto t0 = std::chrono::steady_clock::now();
  const Dataset ds = load_dataset(fox.string(), skip);
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_EQ(ds.train.size() + ds.test.size(), 50u);
  EXPECT_EQ(ds.test.size(), 7u);  // frames 0, 8, ..., 48
  const Intrinsics& k = ds.train[0].intrinsics;
  EXPECT_EQ(k.width, 1080);
  EXPECT_EQ(k.height, 1920);
  EXPECT_EQ(k.model, CameraModel::kOpenCV);
  EXPECT_NEAR(k.fx, 1375.52, 1e-9);
  EXPECT_NEAR(k.distortion.k1, 0.0578421, 1e-12);
  EXPECT_NEAR(k.distortion.p2, 0.00015575, 1e-12);
  EXPECT_EQ(ds.train[0].image_u8.channels, 3);
  EXPECT_NEAR(ds.aabb.min().x(), -2.0 / 0.33, 1e-9);  // aabb_scale 4
  EXPECT_NEAR(ds.aabb.max().x(), 2.0 / 0.33, 1e-9);
  // Every camera inside its box.
  for (const View& v : ds.train) EXPECT_TRUE(ds.aabb.contains(v.c2w.col(3))) << v.name;
  std::printf("fox: %zu train + %zu test views of %dx%d, box [%g, %g]^3, loaded in %.2f s\n", ds.train.size(),
              ds.test.size(), k.width, k.height, ds.aabb.min().x(), ds.aabb.max().x(), secs);
}

TEST(DatasetOptionsRecord, RoundTripsAndRefusesBadValuesNamingTheKey) {
  DatasetOptions o;
  o.downscale = 4;
  o.holdout_every = 0;
  o.skip_missing_images = true;
  o.aabb_scale = 16;
  const DatasetOptions back = dataset_options_from_json(dataset_options_json(o), "snap.pleno");
  EXPECT_EQ(back.downscale, 4);
  EXPECT_EQ(back.holdout_every, 0);
  EXPECT_TRUE(back.skip_missing_images);
  EXPECT_EQ(back.aabb_scale, 16);
  // A snapshot without the record (written before it existed) loads with the defaults.
  EXPECT_EQ(dataset_options_from_json(json(), "snap.pleno").downscale, 1);
  for (const auto& [bad, key] : std::vector<std::pair<json, std::string>>{
           {json{{"downscale", "2"}}, "dataset_options.downscale"},
           {json{{"downscale", 0}}, "dataset_options.downscale"},
           {json{{"holdout_every", -1}}, "dataset_options.holdout_every"},
           {json{{"skip_missing_images", 1}}, "dataset_options.skip_missing_images"},
           {json{{"aabb_scale", -2.0}}, "dataset_options.aabb_scale"},
           {json::array(), "dataset_options"}}) {
    try {
      dataset_options_from_json(bad, "snap.pleno");
      ADD_FAILURE() << "accepted " << bad.dump();
    } catch (const Error& e) {
      const std::string m = e.what();
      EXPECT_NE(m.find("snap.pleno"), std::string::npos) << m;
      EXPECT_NE(m.find(key), std::string::npos) << m;
    }
  }
}

TEST(DatasetOptionsRecord, ASnapshotConfigReadsBackWhatWasRecorded) {
  DatasetOptions o;
  o.downscale = 2;
  const Dataset ds = load_dataset("builtin:default?size=32&views=2&test_views=1", o);
  json config = {{"step", 5}};
  record_dataset(ds, &config);
  const RecordedDataset r = recorded_dataset(config, "snap.pleno");
  EXPECT_EQ(r.spec, "builtin:default?size=32&views=2&test_views=1");
  EXPECT_EQ(r.options.downscale, 2);
  EXPECT_EQ(recorded_dataset(json{{"step", 5}}, "snap.pleno").spec, "");  // names none
  try {
    recorded_dataset(json{{"dataset", 3}}, "snap.pleno");
    ADD_FAILURE() << "accepted a number as the dataset";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("snap.pleno: dataset"), std::string::npos) << e.what();
  }
}

TEST(DatasetOptionsRecord, LoadedDatasetsRememberTheirOptionsAndSnapshotsGetAbsolutePaths) {
  DatasetOptions o;
  o.downscale = 2;
  EXPECT_EQ(load_dataset("builtin:default?size=32&views=2&test_views=1", o).options.downscale, 2);
  EXPECT_EQ(snapshot_dataset_source("builtin:default?size=32"), "builtin:default?size=32");
  const TempDir dir("dataset_source");
  const fs::path sub = fs::path(dir.str()) / "scene";
  fs::create_directories(sub);
  const fs::path old = fs::current_path();
  fs::current_path(dir.str());
  const std::string abs = snapshot_dataset_source("scene");
  EXPECT_TRUE(same_dataset_source("scene", abs));
  EXPECT_TRUE(same_dataset_source("./scene/", abs));
  fs::current_path(old);
  EXPECT_TRUE(fs::path(abs).is_absolute()) << abs;
  EXPECT_TRUE(fs::equivalent(abs, sub)) << abs;
  EXPECT_FALSE(same_dataset_source("builtin:default", abs));
  EXPECT_FALSE(same_dataset_source(abs, abs + "-missing"));
}

}  // namespace
}  // namespace pleno
