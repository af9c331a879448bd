// pleno import's pieces on closed-form cases (sharpness, frame windows, normalisation, aabb_scale,
// COLMAP model files, pose comparison, bad input), the transforms.json it writes read back by the
// loaders, and two end-to-end COLMAP runs (skipped without colmap): photos of the built-in scene
// against its true cameras (self-contained), and a dozen fox photos (skipped without ../shared).
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>

#include "core/camera/pose_alignment.h"
#include "core/data/builtin_scene.h"
#include "core/data/colmap_model_io.h"
#include "core/data/dataset_blender.h"
#include "core/data/dataset_io.h"
#include "core/data/import_capture.h"
#include "core/data/import_frames.h"
#include "core/data/import_transforms.h"
#include "core/data/process_runner.h"
#include "core/image/image_io.h"
#include "core/image/video_writer.h"
#include "core/util/error.h"
#include "core/util/file_util.h"
#include "core/util/log.h"
#include "tests/temp_dir.h"

namespace fs = std::filesystem;

namespace pleno {
namespace {

using pleno::test::TempDir;

std::string test_name() { return ::testing::UnitTest::GetInstance()->current_test_info()->name(); }

template <class F>
std::string error_of(F&& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "(no error)";
}

// A textured test image: smooth gradients plus fine random detail.
ImageU8 textured(int w, int h, uint32_t seed) {
  ImageU8 img(w, h, 3);
  uint32_t s = seed;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      s = s * 1664536u + 1013904223u;
      const int noise = int(s >> 24) - 128;
      for (int c = 0; c < 3; ++c)
        img.at(x, y, c) = uint8_t(std::clamp(128 + (x * 3 + y * (c + 1)) % 64 - 32 + noise / 2, 0, 255));
    }
  return img;
}

ImageU8 box_blur(const ImageU8& src, int radius) {
  ImageU8 out = src;
  for (int y = 0; y < src.height; ++y)
    for (int x = 0; x < src.width; ++x)
      for (int c = 0; c < src.channels; ++c) {
        int sum = 0, n = 0;
        for (int dy = -radius; dy <= radius; ++dy)
          for (int dx = -radius; dx <= radius; ++dx) {
            const int xx = std::clamp(x + dx, 0, src.width - 1), yy = std::clamp(y + dy, 0, src.height - 1);
            sum += src.at(xx, yy, c);
            ++n;
          }
        out.at(x, y, c) = uint8_t((sum + n / 2) / n);
      }
  return out;
}

// ---- sharpness and frame choice ----

TEST(ImportSharpness, ClosedFormStripesAndConstant) {
  // Vertical stripes 0/255 of period 2: the Laplacian is +-510 everywhere in the interior (grey,
  // so luma = value), mean 0 over an even count of interior columns: variance 510^2.
  ImageU8 stripes(10, 6, 3);
  for (int y = 0; y < 6; ++y)
    for (int x = 0; x < 10; ++x)
      for (int c = 0; c < 3; ++c) stripes.at(x, y, c) = x % 2 ? 255 : 0;
  EXPECT_NEAR(laplacian_variance(stripes), 510.0 * 510.0, 1.0);
  EXPECT_NEAR(laplacian_variance_rgb24(stripes.data.data(), 10, 6), 510.0 * 510.0, 1.0);
  EXPECT_EQ(laplacian_variance(ImageU8(10, 6, 3, 77)), 0.0);
  // A linear ramp has zero Laplacian too.
  ImageU8 ramp(12, 8, 1);
  for (int y = 0; y < 8; ++y)
    for (int x = 0; x < 12; ++x) ramp.at(x, y) = uint8_t(10 * x + 5 * y);
  EXPECT_NEAR(laplacian_variance(ramp), 0.0, 1e-6);
  EXPECT_EQ(laplacian_variance(ImageU8(2, 2, 3, 1)), 0.0);
}

TEST(ImportSharpness, PicksTheSharpFrameAmongBlurredCopies) {
  const ImageU8 sharp = textured(96, 64, 7);
  const double s0 = laplacian_variance(sharp);
  const double s1 = laplacian_variance(box_blur(sharp, 1));
  const double s2 = laplacian_variance(box_blur(sharp, 2));
  EXPECT_GT(s0, 2 * s1);
  EXPECT_GT(s1, s2);
  // Three windows of four frames; the sharp frame sits at a different place in each.
  std::vector<double> scores;
  const int sharp_at[3] = {2, 4, 11};
  for (int i = 0; i < 12; ++i) {
    const bool is_sharp = i == sharp_at[0] || i == sharp_at[1] || i == sharp_at[2];
    scores.push_back(laplacian_variance(is_sharp ? sharp : box_blur(sharp, 1 + i % 2)));
  }
  EXPECT_EQ(sharpest_per_window(scores, 3), (std::vector<int64_t>{2, 4, 11}));
}

TEST(ImportSharpness, WindowsCoverAllFrames) {
  std::vector<double> s = {5, 1, 9, 2, 2, 8, 7, 3, 4, 6};  // 10 frames
  // windows [0,3) [3,6) [6,10)
  EXPECT_EQ(sharpest_per_window(s, 3), (std::vector<int64_t>{2, 5, 6}));
  EXPECT_EQ(sharpest_per_window(s, 1), (std::vector<int64_t>{2}));
  EXPECT_EQ(sharpest_per_window(s, 50).size(), 10u);  // more windows than frames: every frame
  EXPECT_TRUE(sharpest_per_window({}, 3).empty());
  EXPECT_EQ(sharpest_per_window({1, 1, 1}, 1), (std::vector<int64_t>{0}));  // ties: earliest
}

// ---- normalisation and export ----

// OpenCV world-to-camera (qvec, tvec) of a camera at `centre` looking at `target`, with `up` the
// world direction that appears up in the image.
ColmapImage look_at_image(uint32_t id, const Eigen::Vector3d& centre, const Eigen::Vector3d& target,
                          const Eigen::Vector3d& up, const std::string& name) {
  const Eigen::Vector3d z = (target - centre).normalized();  // OpenCV forward
  const Eigen::Vector3d x = z.cross(up).normalized();        // right (y down = -up)
  const Eigen::Vector3d y = z.cross(x);                      // down
  Eigen::Matrix3d r_c2w;
  r_c2w << x, y, z;
  const Eigen::Matrix3d r = r_c2w.transpose();
  const Eigen::Quaterniond q(r);
  ColmapImage im;
  im.id = id;
  im.qvec = {q.w(), q.x(), q.y(), q.z()};
  im.tvec = -r * centre;
  im.camera_id = 1;
  im.name = name;
  return im;
}

ColmapCamera opencv_camera(int w, int h) {
  ColmapCamera c;
  c.id = 1;
  c.model = ColmapModel::kOpenCV;
  c.width = w;
  c.height = h;
  c.params = {0.9 * w, 0.91 * w, 0.5 * w + 0.25, 0.5 * h - 0.5, 0.01, -0.002, 0.0003, -0.0001};
  return c;
}

// Eight cameras on a circle of radius 3 around `target`, 1 above it, in a world whose up is `up`.
ColmapSparseModel ring_model(const Eigen::Vector3d& target, const Eigen::Vector3d& up, int n = 8) {
  ColmapSparseModel m;
  m.cameras[1] = opencv_camera(40, 30);
  const Eigen::Vector3d a = up.unitOrthogonal(), b = up.cross(a).normalized();
  for (int i = 0; i < n; ++i) {
    const double t = 2 * M_PI * i / n;
    const Eigen::Vector3d c = target + 3.0 * (std::cos(t) * a + std::sin(t) * b) + 1.0 * up.normalized();
    m.images.push_back(look_at_image(uint32_t(10 + i), c, target, up, "img_" + std::to_string(i) + ".png"));
  }
  return m;
}

TEST(ImportExport, NormalisationMapsKnownCamerasToKnownResults) {
  const Eigen::Vector3d target(5, -2, 7), up = Eigen::Vector3d(0.3, -1, 0.2).normalized();
  const ColmapSparseModel m = ring_model(target, up);
  std::vector<ColmapPoint> pts(2);
  pts[0].xyz = target;                         // the look-at point -> origin
  pts[1].xyz = target + 0.5 * up.normalized();  // half a unit above it -> +Z
  pts[1].rgb[0] = 200;
  std::vector<std::string> all;
  for (const auto& im : m.images) all.push_back(im.name);
  all.push_back("lost.png");
  const ImportedScene s = build_imported_scene(m, pts, all, "images", "model");
  ASSERT_EQ(s.registered.size(), 8u);
  EXPECT_EQ(s.dropped, (std::vector<std::string>{"lost.png"}));
  EXPECT_TRUE(s.normalisation.centre_from_axes);
  EXPECT_NEAR((s.normalisation.centre - target).norm(), 0, 1e-9);
  // Each camera sits at sqrt(3^2 + 1) from the target: the scale makes that 4.
  const double d = std::sqrt(10.0);
  EXPECT_NEAR(s.normalisation.scale, 4.0 / d, 1e-9);
  EXPECT_NEAR(s.points[0].norm(), 0, 1e-9);
  const Eigen::Vector3d above(0, 0, 0.5 * 4.0 / d);
  EXPECT_NEAR((s.points[1] - above).norm(), 0, 1e-9);
  EXPECT_EQ(s.colours[1][0], 200);
  // Every camera: 4 from the origin, 4 / sqrt(10) above the horizontal plane, looking at the origin,
  // its image up (OpenGL +y) in the vertical plane through the optical axis and tilted up.
  const auto& frames = s.transforms["frames"];
  ASSERT_EQ(frames.size(), 8u);
  for (const auto& f : frames) {
    Eigen::Matrix4d t;
    for (int r = 0; r < 4; ++r)
      for (int c = 0; c < 4; ++c) t(r, c) = f["transform_matrix"][r][c].get<double>();
    const Eigen::Vector3d c = t.block<3, 1>(0, 3), fwd = -t.block<3, 1>(0, 2), yup = t.block<3, 1>(0, 1);
    EXPECT_NEAR(c.norm(), 4.0, 1e-9);
    EXPECT_NEAR(c.z(), 4.0 / d, 1e-9);
    EXPECT_NEAR((fwd + c.normalized()).norm(), 0, 1e-9);
    EXPECT_GT(yup.z(), 0.9);
    EXPECT_NEAR((t.block<3, 3>(0, 0).determinant()), 1.0, 1e-9);
  }
  // Intrinsics as COLMAP's OPENCV parameters, once at the top (one shared camera).
  EXPECT_DOUBLE_EQ(s.transforms["fl_x"].get<double>(), 36.0);
  EXPECT_DOUBLE_EQ(s.transforms["cx"].get<double>(), 20.25);
  EXPECT_DOUBLE_EQ(s.transforms["k1"].get<double>(), 0.01);
  EXPECT_DOUBLE_EQ(s.transforms["p2"].get<double>(), -0.0001);
  EXPECT_EQ(s.transforms["w"].get<int>(), 40);
  EXPECT_FALSE(frames[0].contains("fl_x"));
  // Cameras at L-inf <= 4 need a box of half-size >= 4: 1.515 * 4 (aabb_scale 2 gives only 3.03).
  EXPECT_EQ(s.aabb_scale, 4.0);
}

TEST(ImportExport, AabbScaleFromCamerasAndPoints) {
  std::vector<Pose> cams(1, Pose::Identity());
  cams[0].col(3) = Eigen::Vector3d(1, 0, 0);
  EXPECT_EQ(choose_aabb_scale(cams, {}), 1.0);  // 1 <= 1.515
  cams[0].col(3) = Eigen::Vector3d(0, 0, -2);
  EXPECT_EQ(choose_aabb_scale(cams, {}), 2.0);
  // 100 points: 94 inside, 6 far out -> the 95th percentile is far out: box grows to hold it.
  std::vector<Eigen::Vector3d> pts(100, Eigen::Vector3d(0.1, 0.1, 0.1));
  for (int i = 0; i < 6; ++i) pts[size_t(i)] = Eigen::Vector3d(0, 20, 0);
  EXPECT_EQ(choose_aabb_scale(cams, pts), 16.0);  // 1.515 * 16 = 24.2 >= 20
  // 3 stray points out of 100: ignored.
  for (int i = 3; i < 6; ++i) pts[size_t(i)] = Eigen::Vector3d(0.1, 0.1, 0.1);
  EXPECT_EQ(choose_aabb_scale(cams, pts), 2.0);
  cams[0].col(3) = Eigen::Vector3d(1e6, 0, 0);
  EXPECT_EQ(choose_aabb_scale(cams, {}), 128.0);  // capped
}

TEST(ImportExport, WrittenTransformsLoadBackWithTheSamePoses) {
  TempDir tmp(test_name());
  const ColmapSparseModel m = ring_model({1, 2, 3}, {0, -1, 0});
  std::vector<std::string> all;
  for (const auto& im : m.images) {
    all.push_back(im.name);
    write_png((tmp.path / "images" / im.name).string(), textured(40, 30, 3));
  }
  const ImportedScene s = build_imported_scene(m, {}, all, "images", "model");
  write_file_atomic((tmp.path / "transforms.json").string(), s.transforms.dump(2));
  DatasetOptions o;
  o.holdout_every = 0;
  const Dataset ds = load_dataset(tmp.str(), o);
  ASSERT_EQ(ds.train.size(), 8u);
  EXPECT_EQ(ds.aabb_scale, 4.0);
  EXPECT_NEAR(ds.aabb.max().x(), 4 * 1.5151515, 1e-5);
  for (size_t i = 0; i < 8; ++i) {
    Eigen::Matrix4d t;
    for (int r = 0; r < 4; ++r)
      for (int c = 0; c < 4; ++c) t(r, c) = s.transforms["frames"][i]["transform_matrix"][r][c].get<double>();
    EXPECT_NEAR((ds.train[i].c2w - t.topRows<3>()).norm(), 0, 1e-12) << i;
    const Intrinsics& k = ds.train[i].intrinsics;
    EXPECT_EQ(k.model, CameraModel::kOpenCV);
    EXPECT_DOUBLE_EQ(k.fy, 0.91 * 40);
    EXPECT_DOUBLE_EQ(k.cy, 14.5);
    EXPECT_DOUBLE_EQ(k.distortion.k2, -0.002);
    EXPECT_DOUBLE_EQ(k.distortion.p1, 0.0003);
  }
  // And the COLMAP loader reads the same model (as the import leaves it in colmap/sparse/0).
  const auto poses = read_transforms_poses((tmp.path / "transforms.json").string());
  ASSERT_EQ(poses.size(), 8u);
  EXPECT_EQ(poses[0].first, "img_0");
}

// ---- COLMAP model files ----

TEST(ImportColmapModel, TextAndBinaryRoundTrip) {
  TempDir tmp(test_name());
  ColmapSparseModel m = ring_model({0, 0, 0}, {0, 0, 1}, 3);
  ColmapCamera c2;
  c2.id = 7;
  c2.model = ColmapModel::kSimpleRadial;
  c2.width = 640;
  c2.height = 480;
  c2.params = {500.5, 320, 240, -0.0123456789012345};
  m.cameras[7] = c2;
  m.images[2].camera_id = 7;
  std::vector<ColmapPoint> pts(3);
  for (int i = 0; i < 3; ++i) {
    pts[size_t(i)].id = uint64_t(100 + i);
    pts[size_t(i)].xyz = {0.1 * i, -1.0 / 3.0, 1e-7 * i};
    pts[size_t(i)].rgb[0] = uint8_t(i);
    pts[size_t(i)].rgb[2] = 255;
    pts[size_t(i)].error = 0.5 + i;
    pts[size_t(i)].track_length = uint32_t(2 + i);
  }
  for (const bool binary : {false, true}) {
    const std::string dir = (tmp.path / (binary ? "bin" : "txt")).string();
    if (binary)
      write_colmap_model_binary(dir, m, pts);
    else
      write_colmap_model_text(dir, m, pts);
    const ColmapSparseModel r = read_colmap_model(dir);
    const std::vector<ColmapPoint> rp = read_colmap_points(dir);
    ASSERT_EQ(r.cameras.size(), 2u);
    EXPECT_EQ(r.cameras.at(7).model, ColmapModel::kSimpleRadial);
    EXPECT_EQ(r.cameras.at(7).params, c2.params);  // %.17g text is exact
    EXPECT_EQ(r.cameras.at(1).params, m.cameras.at(1).params);
    ASSERT_EQ(r.images.size(), 3u);
    for (size_t i = 0; i < 3; ++i) {
      EXPECT_EQ(r.images[i].name, m.images[i].name);
      EXPECT_EQ(r.images[i].camera_id, m.images[i].camera_id);
      EXPECT_EQ(r.images[i].qvec, m.images[i].qvec);
      EXPECT_EQ(r.images[i].tvec, m.images[i].tvec);
    }
    ASSERT_EQ(rp.size(), 3u);
    for (size_t i = 0; i < 3; ++i) {
      EXPECT_EQ(rp[i].id, pts[i].id);
      EXPECT_EQ(rp[i].xyz, pts[i].xyz);
      EXPECT_EQ(rp[i].rgb[0], pts[i].rgb[0]);
      EXPECT_EQ(rp[i].rgb[2], 255);
      EXPECT_EQ(rp[i].error, pts[i].error);
      EXPECT_EQ(rp[i].track_length, pts[i].track_length);
    }
  }
  // Truncated binary points name the file and the record.
  const std::string bin = (tmp.path / "bin" / "points3D.bin").string();
  std::vector<uint8_t> bytes = read_file_bytes(bin);
  bytes.resize(bytes.size() - 5);
  write_file_atomic(bin, bytes.data(), bytes.size());
  const std::string e = error_of([&] { read_colmap_points_binary(bin); });
  EXPECT_NE(e.find("points3D.bin"), std::string::npos) << e;
  EXPECT_NE(e.find("truncated"), std::string::npos) << e;
  // A text point with an odd track.
  const std::string txt = (tmp.path / "odd.txt").string();
  write_file_atomic(txt, std::string("1 0 0 0 1 2 3 0.5 4\n"));
  const std::string e2 = error_of([&] { read_colmap_points_text(txt); });
  EXPECT_NE(e2.find("line 1"), std::string::npos) << e2;
  EXPECT_NE(e2.find("pairs"), std::string::npos) << e2;
}

TEST(ImportColmapModel, PlyHeaderAndSize) {
  TempDir tmp(test_name());
  const std::string p = (tmp.path / "pts.ply").string();
  write_point_cloud_ply(p, {{1, 2, 3}, {4, 5, 6}}, {{{1, 2, 3}}, {{4, 5, 6}}});
  const std::string text = read_file_text(p);
  EXPECT_NE(text.find("element vertex 2"), std::string::npos);
  const size_t header = text.find("end_header\n") + 11;
  EXPECT_EQ(text.size() - header, 2u * 15u);  // 3 floats + 3 bytes per point
}

TEST(ImportColmapModel, PlyReadsBackAndBadPlysAreErrors) {
  TempDir tmp(test_name());
  const std::string p = (tmp.path / "pts.ply").string();
  write_point_cloud_ply(p, {{1, 2, 3}, {-4, 5.5, 6}}, {{{1, 2, 3}}, {{250, 5, 6}}});
  std::vector<Eigen::Vector3d> xyz;
  std::vector<std::array<uint8_t, 3>> rgb;
  read_point_cloud_ply(p, &xyz, &rgb);
  ASSERT_EQ(xyz.size(), 2u);
  EXPECT_EQ(xyz[1], Eigen::Vector3d(-4, 5.5, 6));
  EXPECT_EQ(rgb[1][0], 250);
  // ASCII with doubles, an extra property and no colours: white.
  const std::string a = (tmp.path / "ascii.ply").string();
  write_file_atomic(a, std::string("ply\nformat ascii 1.0\nelement vertex 2\nproperty double x\nproperty double y\n"
                                   "property double z\nproperty float nx\nend_header\n0 1 2 9\n3 4 5 9\n"));
  read_point_cloud_ply(a, &xyz, &rgb);
  ASSERT_EQ(xyz.size(), 2u);
  EXPECT_EQ(xyz[1], Eigen::Vector3d(3, 4, 5));
  EXPECT_EQ(rgb[0][1], 255);
  // Missing, not a PLY, truncated, no coordinates: errors naming the file.
  auto expect_error = [&](const std::string& file, const std::string& text) {
    const std::string e = error_of([&] { read_point_cloud_ply(file, &xyz, &rgb); });
    EXPECT_NE(e.find(fs::path(file).filename().string()), std::string::npos) << e;
    EXPECT_NE(e.find(text), std::string::npos) << e;
  };
  expect_error((tmp.path / "missing.ply").string(), "no such");
  const std::string junk = (tmp.path / "junk.ply").string();
  write_file_atomic(junk, std::string("\x89PNG garbage"));
  expect_error(junk, "not a PLY");
  std::string bytes = read_file_text(p);
  bytes.resize(bytes.size() - 4);
  const std::string cut = (tmp.path / "cut.ply").string();
  write_file_atomic(cut, bytes);
  expect_error(cut, "truncated");
  const std::string noxyz = (tmp.path / "noxyz.ply").string();
  write_file_atomic(noxyz, std::string("ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_header\n1\n"));
  expect_error(noxyz, "property");
}

// The mapper's snapshots: each new complete one is reported once, in the normalised frame of the
// cameras it has, with its points and colours; a half-written one is skipped until it reads.
TEST(ImportSnapshots, NewSnapshotsAreReportedWithCamerasAndPoints) {
  TempDir tmp(test_name());
  const std::string dir = (tmp.path / "snapshots").string();
  MapperSnapshots snaps(dir);
  ImportedScene s;
  EXPECT_FALSE(snaps.poll({}, &s));  // no folder yet
  fs::create_directories(dir);
  EXPECT_FALSE(snaps.poll({}, &s));
  const ColmapSparseModel full = ring_model({1, 2, 3}, {0, 0, 1}, 8);
  std::vector<std::string> all;
  for (const ColmapImage& im : full.images) all.push_back(im.name);
  std::vector<ColmapPoint> pts(2);
  pts[0].id = 1;
  pts[0].xyz = {1, 2, 3};  // the target: the normalised centre
  pts[0].rgb[0] = 200;
  pts[1].id = 2;
  pts[1].xyz = {1, 2, 4};
  ColmapSparseModel part = full;
  part.images.resize(4);
  write_colmap_model_binary(dir + "/0000001000", part, {pts[0]});
  ASSERT_TRUE(snaps.poll(all, &s));
  EXPECT_EQ(s.registered.size(), 4u);
  EXPECT_EQ(s.dropped.size(), 4u);
  ASSERT_EQ(s.cameras.size(), 4u);
  ASSERT_EQ(s.intrinsics.size(), 4u);
  EXPECT_EQ(s.intrinsics[0].width, 40);
  ASSERT_EQ(s.points.size(), 1u);
  EXPECT_EQ(s.colours[0][0], 200);
  EXPECT_FALSE(snaps.poll(all, &s));  // nothing new
  // A half-written newer snapshot (cameras only) is not reported; once complete, it is.
  const std::string next = dir + "/0000002000";
  write_colmap_model_binary(next, full, pts);
  const std::string images_bin = next + "/images.bin";
  const std::vector<uint8_t> images = read_file_bytes(images_bin);
  fs::remove(images_bin);
  EXPECT_FALSE(snaps.poll(all, &s));
  write_file_atomic(images_bin, images.data(), images.size());
  ASSERT_TRUE(snaps.poll(all, &s));
  EXPECT_EQ(snaps.read_count(), 2u);
  EXPECT_EQ(s.registered.size(), 8u);
  ASSERT_EQ(s.points.size(), 2u);
  // The same frame as the exported scene of that model: cameras at mean distance 4 around the
  // target, and the poses match build_imported_scene's transforms.json.
  const ImportedScene e = build_imported_scene(full, pts, all, "images", "model");
  for (size_t i = 0; i < 8; ++i) {
    EXPECT_NEAR((s.cameras[i].col(3) - e.cameras[i].col(3)).norm(), 0, 1e-9);
    EXPECT_NEAR(s.cameras[i].col(3).norm(), kCaptureCameraRadius, 1e-6);
    for (int r = 0; r < 3; ++r)
      EXPECT_NEAR(e.transforms["frames"][i]["transform_matrix"][r][3].get<double>(), e.cameras[i].col(3)[r], 1e-12);
  }
  EXPECT_NEAR(s.points[0].norm(), 0, 1e-6);
  // An older snapshot appearing late is ignored.
  write_colmap_model_binary(dir + "/0000001500", part, pts);
  EXPECT_FALSE(snaps.poll(all, &s));
  EXPECT_GE(mapper_snapshot_interval(10), 2);
  EXPECT_EQ(mapper_snapshot_interval(300), 20);
}

TEST(ImportSnapshots, DatasetPointCloudPath) {
  TempDir tmp(test_name());
  EXPECT_EQ(dataset_point_cloud_path(tmp.str()), "");  // no transforms.json
  EXPECT_EQ(dataset_point_cloud_path("builtin:default"), "");
  write_file_atomic((tmp.path / "transforms.json").string(), std::string("{\"ply_file_path\": \"sparse_points.ply\", \"frames\": []}"));
  EXPECT_EQ(dataset_point_cloud_path(tmp.str()), (tmp.path / "sparse_points.ply").string());
  EXPECT_EQ(dataset_point_cloud_path((tmp.path / "transforms.json").string()), (tmp.path / "sparse_points.ply").string());
  write_file_atomic((tmp.path / "transforms.json").string(),
                    std::string("{\"ply_file_path\": \"p.ply\", \"camera_model\": \"OPENCV\", \"frames\": []}"));
  EXPECT_EQ(dataset_point_cloud_path(tmp.str()), "");  // re-normalised poses: another frame
  write_file_atomic((tmp.path / "transforms.json").string(), std::string("{not json"));
  EXPECT_EQ(dataset_point_cloud_path(tmp.str()), "");
}

// ---- pose comparison ----

TEST(ImportPoseComparison, RotationErrorAfterSimilarity) {
  EXPECT_NEAR(rotation_angle_degrees(Eigen::Matrix3d::Identity(),
                                     Eigen::AngleAxisd(30 * M_PI / 180, Eigen::Vector3d(1, 2, 3).normalized())
                                         .toRotationMatrix()),
              30.0, 1e-9);
  EXPECT_NEAR(rotation_angle_degrees(Eigen::Matrix3d::Identity(),
                                     Eigen::AngleAxisd(1e-6, Eigen::Vector3d::UnitZ()).toRotationMatrix()),
              1e-6 * 180 / M_PI, 1e-12);
  // Reference: 10 cameras; test: the same under a similarity (scale 0.3, rotation, shift), with
  // camera 4 rotated by a further 2 degrees and moved.
  std::vector<Pose> ref, test;
  const Eigen::Matrix3d g = Eigen::AngleAxisd(1.0, Eigen::Vector3d(0.2, 0.9, -0.3).normalized()).toRotationMatrix();
  const Eigen::Vector3d shift(4, -5, 6);
  for (int i = 0; i < 10; ++i) {
    Pose p;
    p.leftCols<3>() = Eigen::AngleAxisd(0.3 * i, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    p.col(3) = Eigen::Vector3d(3 * std::cos(0.6 * i), 3 * std::sin(0.6 * i), 0.2 * i);
    ref.push_back(p);
    Pose q;
    q.leftCols<3>() = g * p.leftCols<3>();
    q.col(3) = 0.3 * (g * p.col(3)) + shift;
    test.push_back(q);
  }
  PoseComparison c = compare_poses(test, ref);
  EXPECT_NEAR(c.alignment.scale, 1 / 0.3, 1e-9);
  EXPECT_NEAR(c.max_rotation_deg, 0, 1e-6);
  EXPECT_NEAR(c.max_centre_rel, 0, 1e-9);
  test[4].leftCols<3>() = test[4].leftCols<3>() * Eigen::AngleAxisd(2 * M_PI / 180, Eigen::Vector3d::UnitX()).toRotationMatrix();
  c = compare_poses(test, ref);
  EXPECT_NEAR(c.rotation_deg[4], 2.0, 1e-6);
  EXPECT_NEAR(c.rotation_deg[3], 0.0, 1e-6);
  EXPECT_NEAR(c.median_rotation_deg, 0.0, 1e-6);
  EXPECT_NEAR(c.max_rotation_deg, 2.0, 1e-6);
  EXPECT_GT(c.spread, 1.0);
  EXPECT_NE(error_of([&] { compare_poses({test[0], test[1]}, {ref[0], ref[1]}); }).find("at least 3"),
            std::string::npos);
}

// ---- bad input ----

TEST(ImportBadInput, EmptyFolderMissingInputAndMissingColmap) {
  TempDir tmp(test_name());
  fs::create_directories(tmp.path / "empty");
  std::ofstream(tmp.path / "empty" / "notes.txt") << "not a photo";
  ImportOptions o;
  o.out_dir = (tmp.path / "out").string();
  o.colmap = "/bin/true";  // found, so the input is what fails
  o.input = (tmp.path / "empty").string();
  std::string e = error_of([&] { run_import(o); });
  EXPECT_NE(e.find("no photos found"), std::string::npos) << e;
  EXPECT_NE(e.find("empty"), std::string::npos) << e;
  EXPECT_FALSE(fs::exists(tmp.path / "out" / "transforms.json"));
  o.input = (tmp.path / "nothing_here").string();
  e = error_of([&] { run_import(o); });
  EXPECT_NE(e.find("nothing_here"), std::string::npos) << e;
  EXPECT_NE(e.find("no such"), std::string::npos) << e;
  // COLMAP missing: names it and says how to install.
  o.input = (tmp.path / "empty").string();
  o.colmap = (tmp.path / "no" / "colmap").string();
  e = error_of([&] { run_import(o); });
  EXPECT_NE(e.find("COLMAP not found"), std::string::npos) << e;
  EXPECT_NE(e.find("apt-get install colmap"), std::string::npos) << e;
  // An unknown lens model is refused by name before COLMAP is looked for.
  o.camera_model = "PINHOLE_PLUS";
  e = error_of([&] { run_import(o); });
  EXPECT_NE(e.find("--camera-model"), std::string::npos) << e;
  EXPECT_NE(e.find("PINHOLE_PLUS"), std::string::npos) << e;
  EXPECT_NE(e.find("SIMPLE_RADIAL"), std::string::npos) << e;
}

TEST(ImportBadInput, UnreadableVideo) {
  if (find_program("ffprobe").empty() || find_program("ffmpeg").empty()) GTEST_SKIP() << "ffmpeg/ffprobe not installed";
  TempDir tmp(test_name());
  const fs::path v = tmp.path / "clip.mp4";
  std::ofstream(v) << "this is not a video";
  ImportOptions o;
  o.input = v.string();
  o.out_dir = (tmp.path / "out").string();
  o.colmap = "/bin/true";
  const std::string e = error_of([&] { run_import(o); });
  EXPECT_NE(e.find("clip.mp4"), std::string::npos) << e;
  EXPECT_NE(e.find("cannot read it as a video"), std::string::npos) << e;
  EXPECT_FALSE(fs::exists(tmp.path / "out" / "transforms.json"));
}

TEST(ImportBadInput, TooFewImagesAndFailingColmap) {
  TempDir tmp(test_name());
  fs::create_directories(tmp.path / "two");
  write_png((tmp.path / "two" / "a.png").string(), textured(32, 24, 1));
  write_png((tmp.path / "two" / "b.png").string(), textured(32, 24, 2));
  ImportOptions o;
  o.input = (tmp.path / "two").string();
  o.out_dir = (tmp.path / "out").string();
  o.colmap = "/bin/true";
  std::string e = error_of([&] { run_import(o); });
  EXPECT_NE(e.find("2 image(s)"), std::string::npos) << e;
  // A COLMAP that fails: the stage, the exit status and the log are named; no transforms.json.
  write_png((tmp.path / "two" / "c.png").string(), textured(32, 24, 3));
  o.colmap = "/bin/false";
  e = error_of([&] { run_import(o); });
  EXPECT_NE(e.find("features"), std::string::npos) << e;
  EXPECT_NE(e.find("exit status 1"), std::string::npos) << e;
  EXPECT_NE(e.find("colmap.log"), std::string::npos) << e;
  EXPECT_FALSE(fs::exists(tmp.path / "out" / "transforms.json"));
  EXPECT_TRUE(fs::exists(tmp.path / "out" / "images" / "c.png"));  // the frames stage finished
}

TEST(ImportFrames, PhotosDownscaledAndVideoSharpestFrames) {
  TempDir tmp(test_name());
  fs::create_directories(tmp.path / "in");
  write_png((tmp.path / "in" / "b.png").string(), textured(33, 20, 1));
  write_png((tmp.path / "in" / "a.PNG").string(), textured(33, 20, 2));
  std::ofstream(tmp.path / "in" / "readme.md") << "x";
  const auto imgs = import_photos((tmp.path / "in").string(), (tmp.path / "out").string(), 2);
  ASSERT_EQ(imgs.size(), 2u);
  EXPECT_EQ(imgs[0].name, "a.PNG");
  const ImageInfo info = probe_image((tmp.path / "out" / "b.png").string());
  EXPECT_EQ(info.width, 16);
  EXPECT_EQ(info.height, 10);

  if (find_program("ffmpeg").empty() || find_program("ffprobe").empty()) GTEST_SKIP() << "ffmpeg not installed";
  // A 12-frame video: frames 1, 6 and 10 sharp, the rest blurred; 3 windows of 4 frames.
  const ImageU8 sharp = textured(64, 48, 9);
  const std::string video = (tmp.path / "clip.mp4").string();
  {
    VideoOptions vo;
    vo.fps = 12;
    vo.crf = 0;
    VideoWriter w(video, 64, 48, vo);
    for (int i = 0; i < 12; ++i) {
      const bool is_sharp = i == 1 || i == 6 || i == 10;
      const ImageU8 f = is_sharp ? sharp : box_blur(sharp, 2);
      w.write_frame(f.data.data());
    }
    w.finish();
  }
  const auto frames = import_video(video, (tmp.path / "vid").string(), 3, 1, (tmp.path / "v.log").string());
  ASSERT_EQ(frames.size(), 3u);
  EXPECT_EQ(frames[0].name, "frame_00001.jpg");
  EXPECT_EQ(frames[1].name, "frame_00006.jpg");
  EXPECT_EQ(frames[2].name, "frame_00010.jpg");
  EXPECT_GT(frames[0].sharpness, 0);
  EXPECT_TRUE(fs::exists(tmp.path / "vid" / "frame_00006.jpg"));
}

// ---- end to end ----

// The COLMAP program the end-to-end tests run, or "" with the reason in *why (they then skip).
std::string colmap_or_reason(std::string* why) {
  try {
    return find_colmap();
  } catch (const Error& e) {
    *why = e.what();
    return "";
  }
}

// 36 photos of the built-in scene with its unbounded surround (a textured sphere close around
// the cameras: parallax everywhere, and random mosaics a matcher can tell apart) from a turntable
// orbit, in DIR/cap/images; returns the true scene.
Dataset write_turntable_capture(const fs::path& dir) {
  BuiltinSceneOptions so;
  so.train_views = 1;  // one view from the spiral (30 degrees up), the rest an orbit at 15-35 degrees
  so.test_views = 35;
  so.size = 320;
  so.supersample = 2;
  so.surround = 5.5;
  Dataset truth = make_builtin_scene(so);
  EXPECT_EQ(write_photo_capture(truth, (dir / "cap").string()), 36u);
  return truth;
}

// The import of write_turntable_capture's photos into DIR/ds.
ImportOptions turntable_import(const fs::path& dir, const std::string& colmap) {
  ImportOptions o;
  o.input = (dir / "cap" / "images").string();
  o.out_dir = (dir / "ds").string();
  o.matcher = ImportMatcher::kSequential;  // the orbit's order, as a video's
  o.sift_max_image_size = 320;
  o.sift_max_features = 1024;
  o.camera_model = "PINHOLE";  // the truth's lens; see BuiltinPhotosRecoverTheTrueCameras
  o.colmap = colmap;
  return o;
}

// The turntable photos imported by COLMAP and aligned to the true cameras by a similarity. Also
// checks the viewer's live model (on_model, fed by the mapper's snapshots) against the real mapper.
TEST(ImportEndToEnd, BuiltinPhotosRecoverTheTrueCameras) {
  std::string why;
  const std::string colmap = colmap_or_reason(&why);
  if (colmap.empty()) GTEST_SKIP() << why;
  TempDir tmp(test_name());
  const Dataset truth = write_turntable_capture(tmp.path);
  ASSERT_FALSE(::testing::Test::HasFailure());
  ImportOptions o = turntable_import(tmp.path, colmap);
  std::vector<size_t> live;  // cameras in each on_model call, in order
  o.on_model = [&](const ImportedScene& sc) {
    EXPECT_EQ(sc.cameras.size(), sc.registered.size());
    EXPECT_FALSE(sc.points.empty());
    live.push_back(sc.cameras.size());
  };
  const auto t0 = std::chrono::steady_clock::now();
  const ImportResult r = run_import(o);
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  ASSERT_EQ(r.scene.registered.size(), 36u) << "dropped: " << r.scene.dropped.size();
  // The live model grew through the mapper's snapshots to every camera (at least one snapshot
  // before the end, then the mapped and the refined model, both complete).
  ASSERT_GE(live.size(), 3u);
  EXPECT_LT(live.front(), 36u);
  for (size_t i = 1; i < live.size(); ++i) EXPECT_GE(live[i], live[i - 1]) << i;
  EXPECT_EQ(live.back(), 36u);
  // Against the truth: every imported camera is one of the 36 true ones.
  const TransformsComparison t =
      compare_transforms(r.transforms_path, (tmp.path / "cap" / "reference_transforms.json").string());
  ASSERT_EQ(t.reference, 36u);
  ASSERT_EQ(t.names.size(), t.imported);
  const PoseComparison& c = t.poses;
  std::printf("builtin x36 at 320x320: imported in %.1f s, rotation error median %.3f / max %.3f deg, centre error "
              "median %.3f%% / max %.3f%%\n",
              secs, c.median_rotation_deg, c.max_rotation_deg, 100 * c.median_centre_rel, 100 * c.max_centre_rel);
  EXPECT_LT(c.median_rotation_deg, 1.0);
  EXPECT_LT(c.max_rotation_deg, 3.0);
  EXPECT_LT(c.median_centre_rel, 0.02);
  EXPECT_LT(c.max_centre_rel, 0.06);
  // The lens COLMAP recovered casts the true rays: a 9 x 9 grid of pixels' ray directions
  // against the true camera's, after the rotation that best aligns the two bundles (a principal
  // point off by a pixel or two is absorbed by a small rotation of the camera, checked above).
  // The import estimates the truth's model, PINHOLE: with OPENCV's k1 k2 p1 p2 as well, this
  // orbit's small depth range let COLMAP trade the focal length against k1 from run to run (29
  // runs: fx 412-482 px for 444, rays off by a median 0.06-1.39 deg; CI failed the 1-degree bound
  // once). PINHOLE, 10 runs: fx within 0.7%, rays off by a median 0.03-0.07 / max 0.05-0.16 deg
  // (1 px is 0.13 deg).
  const Dataset ds = load_dataset(o.out_dir);
  const Intrinsics& got = ds.train[0].intrinsics;
  const Intrinsics& want = truth.train[0].intrinsics;
  ASSERT_EQ(got.width, want.width);
  ASSERT_EQ(got.height, want.height);
  Eigen::Matrix3Xd a(3, 81), b(3, 81);
  for (int j = 0; j < 9; ++j)
    for (int i = 0; i < 9; ++i) {
      const Eigen::Vector2d px(want.width * (0.5 + i) / 9.0, want.height * (0.5 + j) / 9.0);
      a.col(j * 9 + i) = pixel_to_camera_direction(got, px).normalized();
      b.col(j * 9 + i) = pixel_to_camera_direction(want, px).normalized();
    }
  const Eigen::Matrix3d rot = Eigen::umeyama(a, b, false).topLeftCorner<3, 3>();
  std::vector<double> ray_deg;
  for (int k = 0; k < 81; ++k)
    ray_deg.push_back(std::acos(std::clamp((rot * a.col(k)).dot(b.col(k)), -1.0, 1.0)) * 180.0 / M_PI);
  std::sort(ray_deg.begin(), ray_deg.end());
  std::printf("focal %.2f / %.2f px (true %.2f), centre (%.1f, %.1f) px, k1 %.4f k2 %.4f: rays off by median %.3f / "
              "max %.3f deg after a %.2f deg rotation\n",
              got.fx, got.fy, want.fx, got.cx, got.cy, got.distortion.k1, got.distortion.k2, ray_deg[40],
              ray_deg.back(), Eigen::AngleAxisd(rot).angle() * 180.0 / M_PI);
  EXPECT_NEAR(got.fx, want.fx, 0.03 * want.fx);
  EXPECT_NEAR(got.fy, want.fy, 0.03 * want.fy);
  EXPECT_LT(ray_deg[40], 0.3);
  EXPECT_LT(ray_deg.back(), 0.6);
}

TEST(ImportEndToEnd, AMappingThatStallsPartwayIsMappedAgain) {
  // COLMAP's mapper now and then stops partway around a capture that registers whole in other
  // runs. A wrapper around the real COLMAP makes the first mapper run see only 30 of the 36
  // photos (--image_list_path); the import must map again and keep the complete model.
  std::string why;
  const std::string colmap = colmap_or_reason(&why);
  if (colmap.empty()) GTEST_SKIP() << why;
  TempDir tmp(test_name());
  write_turntable_capture(tmp.path);
  ASSERT_FALSE(::testing::Test::HasFailure());
  const fs::path wrapper = tmp.path / "colmap_stalls_once.sh";
  {
    std::ofstream w(wrapper);
    w << "#!/bin/sh\n"
         "if [ \"$1\" = mapper ] && [ ! -e '" << (tmp.path / "mapped_once").string() << "' ]; then\n"
         "  touch '" << (tmp.path / "mapped_once").string() << "'\n"
         "  ls '" << (tmp.path / "cap" / "images").string() << "' | sort | head -n 30 > '" << (tmp.path / "list.txt").string() << "'\n"
         "  exec '" << colmap << "' \"$@\" --image_list_path '" << (tmp.path / "list.txt").string() << "'\n"
         "fi\n"
         "exec '" << colmap << "' \"$@\"\n";
  }
  fs::permissions(wrapper, fs::perms::owner_all);
  ImportOptions o = turntable_import(tmp.path, wrapper.string());
  std::vector<std::string> details;
  std::vector<double> mapping;  // the mapping stage's fractions, in order
  o.progress = [&](const ImportProgress& p) {
    details.push_back(p.detail);
    if (p.name == "mapping") mapping.push_back(p.fraction);
  };
  const ImportResult r = run_import(o);
  EXPECT_TRUE(fs::exists(tmp.path / "mapped_once"));  // the wrapper did cut the first run short
  // The bar goes on from where the first run stopped (at 30 of 36 it stood at 0.75 and stepped
  // back to 0.5 at the retry).
  ASSERT_FALSE(mapping.empty());
  for (size_t i = 1; i < mapping.size(); ++i) EXPECT_GE(mapping[i], mapping[i - 1]) << "report " << i;
  EXPECT_EQ(mapping.back(), 1.0);
  EXPECT_EQ(r.scene.registered.size(), 36u) << "dropped: " << r.scene.dropped.size();
  EXPECT_TRUE(std::any_of(details.begin(), details.end(), [](const std::string& d) {
    return d.find("/36 images registered; mapping again") != std::string::npos;
  }));
  EXPECT_FALSE(fs::exists(tmp.path / "ds" / "colmap" / "mapper_retry"));
  EXPECT_EQ(load_dataset(o.out_dir).train.size() + load_dataset(o.out_dir).test.size(), 36u);
}

TEST(ImportEndToEnd, DozenFoxPhotos) {
  const fs::path fox = fs::path(PLENO_SHARED_DATA_DIR) / "fox";
  if (!fs::is_regular_file(fox / "transforms.json") || !fs::is_directory(fox / "images"))
    GTEST_SKIP() << "instant-ngp fox capture not found at " << fox << "; skipping the COLMAP end-to-end import";
  std::string why;
  const std::string colmap = colmap_or_reason(&why);
  if (colmap.empty()) GTEST_SKIP() << why;
  TempDir tmp(test_name());
  fs::create_directories(tmp.path / "photos");
  // The first 12 photos in name order (0001 .. 0021, neighbours along the capture): enough overlap
  // for sequential matching.
  const std::vector<std::string> names = list_photos((fox / "images").string());
  ASSERT_GE(names.size(), 12u);
  for (size_t i = 0; i < 12; ++i) fs::copy_file(fox / "images" / names[i], tmp.path / "photos" / names[i]);
  ImportOptions o;
  o.input = (tmp.path / "photos").string();
  o.out_dir = (tmp.path / "ds").string();
  o.downscale = 3;  // 360 x 640
  o.matcher = ImportMatcher::kSequential;
  o.sift_max_image_size = 640;
  o.sift_max_features = 2048;
  std::vector<std::string> stages_seen;
  o.progress = [&](const ImportProgress& p) {
    if (p.finished) stages_seen.push_back(p.name);
  };
  const auto t0 = std::chrono::steady_clock::now();
  const ImportResult r = run_import(o);
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_EQ(stages_seen.size(), 6u);
  EXPECT_EQ(r.scene.registered.size(), 12u);
  ASSERT_TRUE(fs::exists(r.transforms_path));
  ASSERT_TRUE(fs::exists(r.ply_path));
  EXPECT_GT(r.scene.points.size(), 100u);
  // Against the shipped poses: every imported camera is in them.
  const TransformsComparison t = compare_transforms(r.transforms_path, (fox / "transforms.json").string());
  ASSERT_EQ(t.names.size(), t.imported);
  const PoseComparison& c = t.poses;
  std::printf("fox x12 at 360x640: imported in %.1f s, median rotation error %.3f deg, median centre error %.2f%%\n",
              secs, c.median_rotation_deg, 100 * c.median_centre_rel);
  EXPECT_LT(c.median_rotation_deg, 2.0);
  EXPECT_LT(c.median_centre_rel, 0.05);
  // The dataset trains with the existing loader: 12 views, OpenCV lens, images at 360 x 640.
  const Dataset ds = load_dataset(o.out_dir);
  EXPECT_EQ(ds.train.size() + ds.test.size(), 12u);
  EXPECT_EQ(ds.train[0].width(), 360);
  EXPECT_EQ(ds.train[0].intrinsics.model, CameraModel::kOpenCV);
  // Re-running resumes every stage.
  std::vector<bool> resumed;
  o.progress = [&](const ImportProgress& p) {
    if (p.finished) resumed.push_back(p.resumed);
  };
  const ImportResult r2 = run_import(o);
  EXPECT_EQ(resumed, std::vector<bool>(6, true));
  EXPECT_EQ(r2.scene.registered.size(), 12u);
}

}  // namespace
}  // namespace pleno
