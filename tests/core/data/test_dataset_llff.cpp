// The LLFF loader (poses_bounds.npy + images/, images_K/) on fixtures written here: the .npy
// reader, the axis convention, intrinsics scaling, the normalisation, images_K selection, and
// broken files (truncated data, bad header, rows against images).
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cstring>
#include <filesystem>
#include <fstream>

#include "core/data/dataset_io.h"
#include "core/data/dataset_llff.h"
#include "core/image/image_io.h"
#include "core/util/error.h"
#include "core/util/log.h"
#include "tests/temp_dir.h"

namespace fs = std::filesystem;

namespace pleno {
namespace {

using pleno::test::TempDir;

std::string test_name() { return ::testing::UnitTest::GetInstance()->current_test_info()->name(); }

// A version-1 .npy file of float64 values with the given shape (header padded to 64 bytes).
std::string npy_bytes(const std::vector<size_t>& shape, const std::vector<double>& data, const std::string& descr = "<f8",
                      bool fortran = false) {
  std::string sh = "(";
  for (size_t i = 0; i < shape.size(); ++i) sh += std::to_string(shape[i]) + (shape.size() == 1 || i + 1 < shape.size() ? ", " : "");
  sh += ")";
  std::string header = "{'descr': '" + descr + "', 'fortran_order': " + (fortran ? "True" : "False") + ", 'shape': " + sh + ", }";
  while ((10 + header.size() + 1) % 64) header += ' ';
  header += '\n';
  std::string out = "\x93NUMPY";
  out += char(1);
  out += char(0);
  out += char(header.size() & 0xff);
  out += char(header.size() >> 8);
  out += header;
  out.append(reinterpret_cast<const char*>(data.data()), data.size() * sizeof(double));
  return out;
}

void write(const fs::path& p, const std::string& bytes) {
  fs::create_directories(p.parent_path());
  std::ofstream(p, std::ios::binary) << bytes;
}

// One row: OpenGL camera-to-world `c2w` stored as LLFF's [down, right, back | t | hwf], bounds.
std::vector<double> llff_row(const Pose& c2w, double h, double w, double f, double near, double far) {
  Eigen::Matrix<double, 3, 5> m;
  m.col(0) = -c2w.col(1);  // down
  m.col(1) = c2w.col(0);   // right
  m.col(2) = c2w.col(2);   // back
  m.col(3) = c2w.col(3);
  m.col(4) = Eigen::Vector3d(h, w, f);
  std::vector<double> r;
  for (int row = 0; row < 3; ++row)
    for (int c = 0; c < 5; ++c) r.push_back(m(row, c));
  r.push_back(near);
  r.push_back(far);
  return r;
}

// Three cameras side by side looking down world -Y (OpenGL -z mapped there), up = world +X.
struct Fixture {
  std::vector<Pose> poses;
  std::vector<double> data;
  Fixture() {
    for (int i = 0; i < 3; ++i) {
      Pose p;
      // right = +Z, up = +X, back = +Y (looking down -Y)
      p.col(0) = Eigen::Vector3d(0, 0, 1);
      p.col(1) = Eigen::Vector3d(1, 0, 0);
      p.col(2) = Eigen::Vector3d(0, 1, 0);
      p.col(3) = Eigen::Vector3d(0.0, 10.0, 0.5 * i);
      poses.push_back(p);
      const auto r = llff_row(p, 40, 60, 50, 2.0, 6.0);
      data.insert(data.end(), r.begin(), r.end());
    }
  }
};

ImageU8 grey(int w, int h) { return ImageU8(w, h, 3, 100); }

TEST(DatasetLlff, LoadsPosesIntrinsicsAndNormalises) {
  TempDir tmp(test_name());
  const Fixture f;
  write(tmp.path / "poses_bounds.npy", npy_bytes({3, 17}, f.data));
  for (int i = 0; i < 3; ++i) write_png((tmp.path / "images" / strprintf("im%d.png", i)).string(), grey(60, 40));
  for (int i = 0; i < 3; ++i) write_png((tmp.path / "images_4" / strprintf("im%d.png", i)).string(), grey(15, 10));
  ASSERT_TRUE(is_llff_dataset(tmp.str()));
  DatasetOptions o;
  o.holdout_every = 0;
  const Dataset ds = load_dataset(tmp.str(), o);
  ASSERT_EQ(ds.train.size(), 3u);
  const Intrinsics& k = ds.train[0].intrinsics;
  EXPECT_EQ(k.width, 60);
  EXPECT_DOUBLE_EQ(k.fx, 50);
  EXPECT_DOUBLE_EQ(k.cy, 20);
  EXPECT_EQ(k.model, CameraModel::kPinhole);
  // Normalised: up (+X) onto +Z; the centre 4 = (2 + 6) / 2 in front of the camera centroid
  // (0, 10, 0.5) along -Y, i.e. (0, 6, 0.5); cameras at mean distance 4 from it; they still look
  // at it, now horizontally.
  for (int i = 0; i < 3; ++i) {
    const Pose& p = ds.train[size_t(i)].c2w;
    EXPECT_NEAR(p.col(1).z(), 1.0, 1e-9) << i;  // image up = world +Z
    EXPECT_NEAR(p.col(2).z(), 0.0, 1e-9) << i;
  }
  const double d1 = std::sqrt(16.0 + 0.25);  // the outer cameras; the middle one at 4
  const double scale = 4.0 / ((4.0 + 2 * d1) / 3.0);
  EXPECT_NEAR(ds.train[1].c2w.col(3).norm(), 4.0 * scale, 1e-9);
  EXPECT_NEAR(ds.train[0].c2w.col(3).norm(), d1 * scale, 1e-9);
  EXPECT_NEAR((ds.train[1].c2w.col(3).normalized() - ds.train[1].c2w.col(2)).norm(), 0, 1e-9);
  // --downscale 4 takes images_4 as they are, focal scaled by 15 / 60.
  o.downscale = 4;
  const Dataset d4 = load_dataset(tmp.str(), o);
  EXPECT_EQ(d4.train[0].width(), 15);
  EXPECT_DOUBLE_EQ(d4.train[0].intrinsics.fx, 12.5);
  // --downscale 2 shrinks images/ (no images_2).
  o.downscale = 2;
  EXPECT_EQ(load_dataset(tmp.str(), o).train[0].width(), 30);
  // Default hold-out: every 8th -> view 0 is the test view.
  EXPECT_EQ(load_dataset(tmp.str()).test.size(), 1u);
}

std::string load_error(const std::string& dir) {
  try {
    load_dataset(dir);
  } catch (const Error& e) {
    return e.what();
  }
  return "(no error)";
}

TEST(DatasetLlff, BrokenFilesAreNamed) {
  TempDir tmp(test_name());
  const Fixture f;
  for (int i = 0; i < 3; ++i) write_png((tmp.path / "images" / strprintf("im%d.png", i)).string(), grey(60, 40));
  const fs::path npy = tmp.path / "poses_bounds.npy";
  // Truncated data.
  std::string b = npy_bytes({3, 17}, f.data);
  write(npy, b.substr(0, b.size() - 20));
  std::string e = load_error(tmp.str());
  EXPECT_NE(e.find("poses_bounds.npy"), std::string::npos) << e;
  EXPECT_NE(e.find("truncated"), std::string::npos) << e;
  // Not an .npy.
  write(npy, "hello world, not numpy");
  e = load_error(tmp.str());
  EXPECT_NE(e.find("not a NumPy"), std::string::npos) << e;
  // Wrong shape.
  write(npy, npy_bytes({3, 15}, std::vector<double>(f.data.begin(), f.data.begin() + 45)));
  e = load_error(tmp.str());
  EXPECT_NE(e.find("N x 17"), std::string::npos) << e;
  // Wrong dtype / Fortran order.
  write(npy, npy_bytes({3, 17}, f.data, ">f8"));
  EXPECT_NE(load_error(tmp.str()).find("dtype"), std::string::npos);
  write(npy, npy_bytes({3, 17}, f.data, "<f8", true));
  EXPECT_NE(load_error(tmp.str()).find("fortran_order"), std::string::npos);
  // Rows against images: 2 rows, 3 images.
  write(npy, npy_bytes({2, 17}, std::vector<double>(f.data.begin(), f.data.begin() + 34)));
  e = load_error(tmp.str());
  EXPECT_NE(e.find("2 poses but 3 images"), std::string::npos) << e;
  // Bad bounds in row 1.
  std::vector<double> bad = f.data;
  bad[17 + 15] = 7.0;  // near > far
  write(npy, npy_bytes({3, 17}, bad));
  e = load_error(tmp.str());
  EXPECT_NE(e.find("row 1"), std::string::npos) << e;
  EXPECT_NE(e.find("near"), std::string::npos) << e;
  // Aspect mismatch.
  write(npy, npy_bytes({3, 17}, f.data));
  write_png((tmp.path / "images" / "im2.png").string(), grey(60, 60));
  e = load_error(tmp.str());
  EXPECT_NE(e.find("im2.png"), std::string::npos) << e;
  EXPECT_NE(e.find("aspect"), std::string::npos) << e;
}

}  // namespace
}  // namespace pleno
