// Camera paths: file round trips, interpolation through the keys, C1 continuity, loops,
// constant speed, shortest-arc rotation and the generators.
#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "core/camera/camera_path_generators.h"
#include "core/camera/camera_path_io.h"
#include "core/camera/camera_path_spline.h"
#include "core/util/error.h"

namespace pleno {
namespace {

constexpr double kPi = 3.14159265358979323846;

Eigen::Quaterniond axis_angle(double deg, const Eigen::Vector3d& axis) {
  return Eigen::Quaterniond(Eigen::AngleAxisd(deg * kPi / 180.0, axis.normalized()));
}

// Angle between two rotations, radians.
double rotation_distance(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  return Eigen::AngleAxisd(a.transpose() * b).angle();
}

// Five keys with uneven times and spacing, turning about several axes.
CameraPath wavy_path(bool loop) {
  CameraPath p;
  const double times[] = {0.0, 0.7, 1.9, 2.4, 4.0};
  for (int i = 0; i < 5; ++i) {
    CameraKey k;
    k.time = times[i];
    k.position = Eigen::Vector3d(std::cos(i * 1.1) * 3, std::sin(i * 0.9) * 2, 0.3 * i * i - 1);
    k.rotation =
        axis_angle(35.0 * i, Eigen::Vector3d(0.2, 0.3, 1)) * axis_angle(10.0 * (i % 3), Eigen::Vector3d(1, 0, 0));
    k.fov_y = (30.0 + 5.0 * i * (i % 2 ? 1 : -0.5)) * kPi / 180.0;
    p.keys.push_back(k);
  }
  p.loop = loop;
  p.loop_duration = loop ? 5.1 : 0.0;
  return p;
}

void expect_same_keys(const CameraPath& a, const CameraPath& b, double tol, bool check_time = true) {
  ASSERT_EQ(a.keys.size(), b.keys.size());
  for (size_t i = 0; i < a.keys.size(); ++i) {
    SCOPED_TRACE("key " + std::to_string(i));
    EXPECT_LT((a.keys[i].position - b.keys[i].position).norm(), tol);
    EXPECT_LT(rotation_distance(a.keys[i].rotation.toRotationMatrix(), b.keys[i].rotation.toRotationMatrix()), tol);
    EXPECT_NEAR(a.keys[i].fov_y, b.keys[i].fov_y, tol);
    if (check_time) {
      EXPECT_NEAR(a.keys[i].time, b.keys[i].time, tol);
    }
  }
}

CameraPath reparse(const CameraPath& p, CameraPathFormat f, const CameraPathIoOptions& o = {}) {
  const std::string text = camera_path_to_json(p, f, o).dump();
  return camera_path_from_json(nlohmann::json::parse(text), "test.json", o);
}

TEST(CameraPath, PlenoJsonRoundTripKeepsKeysAndSettings) {
  CameraPath p = wavy_path(true);
  p.constant_speed = true;
  p.width = 320;
  p.height = 240;
  p.fps = 24;
  const CameraPath q = reparse(p, CameraPathFormat::kPleno);
  expect_same_keys(p, q, 1e-6);
  EXPECT_TRUE(q.loop);
  EXPECT_TRUE(q.constant_speed);
  EXPECT_NEAR(q.loop_duration, 5.1, 1e-12);
  EXPECT_EQ(q.width, 320);
  EXPECT_EQ(q.height, 240);
  EXPECT_EQ(q.fps, 24);
}

TEST(CameraPath, NerfstudioRoundTripKeyframesAndDenseFrames) {
  CameraPath p = wavy_path(true);
  p.width = 200;
  p.height = 100;
  p.fps = 10;
  const nlohmann::json doc = camera_path_to_json(p, CameraPathFormat::kNerfstudio);
  EXPECT_EQ(doc["render_width"], 200);
  EXPECT_EQ(doc["render_height"], 100);
  EXPECT_EQ(doc["keyframes"][0]["matrix"].size(), 16u);
  EXPECT_NEAR(doc["keyframes"][0]["aspect"].get<double>(), 2.0, 1e-12);
  // Keyframes: the keys, their times and the cycle come back.
  CameraPathIoOptions keys_mode;
  keys_mode.nerfstudio_keyframes = true;
  const CameraPath k = camera_path_from_json(doc, "ns.json", keys_mode);
  expect_same_keys(p, k, 1e-6);
  EXPECT_TRUE(k.loop);
  EXPECT_NEAR(k.loop_duration, p.loop_duration, 1e-9);
  // Dense frames (the default): one key per rendered frame at i / fps, equal to the spline.
  const CameraPath d = camera_path_from_json(doc, "ns.json");
  const int frames = path_frame_count(p, 10);
  ASSERT_EQ(int(d.keys.size()), frames);
  EXPECT_EQ(frames, 51);
  EXPECT_FALSE(d.loop);
  const PathSpline s(p);
  for (int i = 0; i < frames; i += 7) {
    const CameraSample c = s.at(path_frame_time(p, i, frames));
    EXPECT_NEAR(d.keys[size_t(i)].time, i / 10.0, 1e-12);
    EXPECT_LT((d.keys[size_t(i)].pose() - c.c2w).cwiseAbs().maxCoeff(), 1e-6) << i;
    EXPECT_NEAR(d.keys[size_t(i)].fov_y, c.fov_y, 1e-6);
  }
  // Reading the dense frames back and rendering them at the file's rate gives the same frames.
  EXPECT_EQ(path_frame_count(d, d.fps), frames);
}

TEST(CameraPath, NerfstudioFlatMatrixIsRowMajor) {
  // A camera at (1, 2, 3) turned 90 degrees about z: x axis -> +y.
  nlohmann::json doc = {{"render_width", 64}, {"render_height", 48}, {"fps", 24}, {"seconds", 1.0 / 24}};
  doc["camera_path"] = {{{"camera_to_world", {0, -1, 0, 1, 1, 0, 0, 2, 0, 0, 1, 3, 0, 0, 0, 1}}, {"fov", 50}}};
  const CameraPath p = camera_path_from_json(doc, "ns.json");
  ASSERT_EQ(p.keys.size(), 1u);
  EXPECT_LT((p.keys[0].position - Eigen::Vector3d(1, 2, 3)).norm(), 1e-12);
  const Eigen::Matrix3d r = p.keys[0].rotation.toRotationMatrix();
  EXPECT_LT((r.col(0) - Eigen::Vector3d(0, 1, 0)).norm(), 1e-12);
  EXPECT_NEAR(p.keys[0].fov_y, 50 * kPi / 180, 1e-12);
  EXPECT_EQ(p.width, 64);
}

TEST(CameraPath, InstantNgpRoundTripAndSpace) {
  CameraPath p = wavy_path(false);
  for (size_t i = 0; i < p.keys.size(); ++i) p.keys[i].time = double(i);  // ngp keys are uniform
  CameraPathIoOptions o;
  o.ngp.scale = 0.25;
  o.ngp.offset = Eigen::Vector3d(0.5, 0.4, 0.6);
  const nlohmann::json doc = camera_path_to_json(p, CameraPathFormat::kInstantNgp, o);
  expect_same_keys(p, reparse(p, CameraPathFormat::kInstantNgp, o), 1e-6);
  // The stored camera is instant-ngp's nerf_matrix_to_ngp of the pose, computed independently:
  // flip the y and z columns, scale + offset the translation, then cycle the rows (x, y, z) <- (y, z, x).
  const Pose c2w = p.keys[2].pose();
  Eigen::Matrix<double, 3, 4> m = c2w;
  m.col(1) *= -1;
  m.col(2) *= -1;
  m.col(3) = m.col(3) * o.ngp.scale + o.ngp.offset;
  Eigen::Matrix<double, 3, 4> ngp;
  ngp.row(0) = m.row(1);
  ngp.row(1) = m.row(2);
  ngp.row(2) = m.row(0);
  const nlohmann::json& k = doc["path"][2];
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(k["T"][size_t(i)].get<double>(), ngp(i, 3), 1e-12);
  const Eigen::Quaterniond q(k["R"][3].get<double>(), k["R"][0].get<double>(), k["R"][1].get<double>(),
                             k["R"][2].get<double>());  // stored [x, y, z, w]
  EXPECT_LT((q.toRotationMatrix() - ngp.leftCols<3>()).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_NEAR(k["fov"].get<double>(), p.keys[2].fov_y * 180 / kPi, 1e-12);
}

TEST(CameraPath, SaveAndLoadFilesInEveryFormat) {
  const CameraPath p = wavy_path(false);
  const std::string dir = ::testing::TempDir();
  for (CameraPathFormat f : {CameraPathFormat::kPleno, CameraPathFormat::kNerfstudio, CameraPathFormat::kInstantNgp}) {
    const std::string file = dir + "/pleno_path_" + std::to_string(int(f)) + ".json";
    save_camera_path(file, p, f);
    CameraPathIoOptions o;
    o.nerfstudio_keyframes = true;
    const CameraPath q = load_camera_path(file, o);
    expect_same_keys(p, q, 1e-6, f != CameraPathFormat::kInstantNgp);
    std::remove(file.c_str());
  }
}

TEST(CameraPath, MalformedJsonNamesTheField) {
  nlohmann::json doc = camera_path_to_json(wavy_path(false), CameraPathFormat::kPleno);
  doc["keyframes"][1]["position"] = {1, 2};
  try {
    camera_path_from_json(doc, "bad.json");
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("bad.json"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("keyframes[1].position"), std::string::npos) << e.what();
  }
  doc = camera_path_to_json(wavy_path(false), CameraPathFormat::kPleno);
  doc["keyframes"][3]["time"] = 0.5;  // before key 2
  EXPECT_THROW(camera_path_from_json(doc, "bad.json"), Error);
  doc = camera_path_to_json(wavy_path(false), CameraPathFormat::kPleno);
  doc["version"] = 7;
  EXPECT_THROW(camera_path_from_json(doc, "bad.json"), Error);
  doc = camera_path_to_json(wavy_path(true), CameraPathFormat::kPleno);
  doc["duration"] = 2.0;  // shorter than the keys' span
  EXPECT_THROW(camera_path_from_json(doc, "bad.json"), Error);
  EXPECT_THROW(camera_path_from_json(nlohmann::json{{"hello", 1}}, "bad.json"), Error);
  nlohmann::json ngp = {{"path", {{{"R", {0, 0, 0, 1}}, {"T", {0, 0}}, {"fov", 40}}}}};
  try {
    camera_path_from_json(ngp, "ngp.json");
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("path[0].T"), std::string::npos) << e.what();
  }
}

TEST(CameraPath, InterpolationPassesThroughKeys) {
  for (bool loop : {false, true}) {
    const CameraPath p = wavy_path(loop);
    const PathSpline s(p);
    for (const CameraKey& k : p.keys) {
      const CameraSample c = s.at(k.time);
      EXPECT_LT((c.c2w.col(3) - k.position).norm(), 1e-9) << loop;
      EXPECT_LT(rotation_distance(c.c2w.leftCols<3>(), k.rotation.toRotationMatrix()), 1e-7) << loop;
      EXPECT_NEAR(c.fov_y, k.fov_y, 1e-9) << loop;
    }
  }
}

// One-sided finite-difference derivatives at time t: position, fov, body angular velocity.
struct Derivative {
  Eigen::Vector3d dp, w;
  double df;
};
Derivative one_sided(const PathSpline& s, double t, double h) {
  const CameraSample a = s.at(t), b = s.at(t + h);
  Derivative d;
  d.dp = (b.c2w.col(3) - a.c2w.col(3)) / h;
  d.df = (b.fov_y - a.fov_y) / h;
  const Eigen::AngleAxisd rel(Eigen::Matrix3d(a.c2w.leftCols<3>().transpose() * b.c2w.leftCols<3>()));
  d.w = rel.axis() * rel.angle() / h;
  return d;
}

TEST(CameraPath, C1ContinuousAtKeysAndTheLoopSeam) {
  const double h = 1e-6;
  for (bool loop : {false, true}) {
    const CameraPath p = wavy_path(loop);
    const PathSpline s(p);
    std::vector<double> times;
    for (size_t i = 1; i + 1 < p.keys.size(); ++i) times.push_back(p.keys[i].time);
    if (loop) times.push_back(p.keys[0].time + p.loop_duration);  // the seam
    for (double t : times) {
      SCOPED_TRACE("t = " + std::to_string(t) + (loop ? " loop" : ""));
      const Derivative left = one_sided(s, t - h, h), right = one_sided(s, t, h);
      EXPECT_LT((left.dp - right.dp).norm(), 1e-3 * (1 + right.dp.norm()));
      EXPECT_LT(std::abs(left.df - right.df), 1e-3 * (1 + std::abs(right.df)));
      EXPECT_LT((left.w - right.w).norm(), 1e-3 * (1 + right.w.norm()));
      // The derivatives are not trivially zero (the check would be vacuous).
      EXPECT_GT(right.dp.norm(), 0.1);
      EXPECT_GT(right.w.norm(), 0.05);
    }
  }
}

TEST(CameraPath, PiecewiseLinearWouldFailTheContinuityCheck) {
  // Guards the continuity test itself: the chords into and out of a key differ.
  const CameraPath p = wavy_path(false);
  const Eigen::Vector3d in = (p.keys[2].position - p.keys[1].position) / (p.keys[2].time - p.keys[1].time);
  const Eigen::Vector3d out = (p.keys[3].position - p.keys[2].position) / (p.keys[3].time - p.keys[2].time);
  EXPECT_GT((in - out).norm(), 1e-3 * (1 + out.norm()));
}

TEST(CameraPath, LoopCloses) {
  const CameraPath p = wavy_path(true);
  const PathSpline s(p);
  const CameraSample a = s.at(p.start_time()), b = s.at(p.start_time() + p.loop_duration);
  EXPECT_LT((a.c2w - b.c2w).cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_NEAR(a.fov_y, b.fov_y, 1e-12);
  // Just before the end approaches the start.
  const CameraSample c = s.at(p.start_time() + p.loop_duration - 1e-6);
  EXPECT_LT((c.c2w.col(3) - a.c2w.col(3)).norm(), 1e-4);
  // Loop frames leave out the end (it is the start): 5.1 s at 10 fps -> 51 frames.
  EXPECT_EQ(path_frame_count(p, 10), 51);
  EXPECT_NEAR(path_frame_time(p, 50, 51), 5.0, 1e-12);
  CameraPath open = wavy_path(false);
  EXPECT_EQ(path_frame_count(open, 10), 41);  // 0 .. 4 s, both ends
  EXPECT_NEAR(path_frame_time(open, 40, 41), 4.0, 1e-12);
}

TEST(CameraPath, ConstantSpeedGivesEqualSteps) {
  // Keys evenly spaced in time but not in space: 0.1, 1, 3 and 0.3 apart.
  CameraPath p;
  const double xs[] = {0.0, 0.1, 1.1, 4.1, 4.4};
  for (int i = 0; i < 5; ++i) {
    CameraKey k;
    k.time = i;
    k.position = Eigen::Vector3d(xs[i], 0.2 * std::sin(double(i)), 0);
    p.keys.push_back(k);
  }
  auto step_spread = [&](bool constant) {
    p.constant_speed = constant;
    const PathSpline s(p);
    // Arc length of each of n equal time steps, as the sum of 16 chords (the path bends sharply
    // near its short first segment, where a single chord would undercount).
    const int n = 400, sub = 16;
    std::vector<double> steps;
    Eigen::Vector3d prev = s.at(0).c2w.col(3);
    for (int i = 1; i <= n; ++i) {
      double arc = 0;
      for (int k = 1; k <= sub; ++k) {
        const Eigen::Vector3d cur = s.at(4.0 * (i - 1 + double(k) / sub) / n).c2w.col(3);
        arc += (cur - prev).norm();
        prev = cur;
      }
      steps.push_back(arc);
    }
    const double lo = *std::min_element(steps.begin(), steps.end()), hi = *std::max_element(steps.begin(), steps.end());
    double sum = 0;
    for (double x : steps) sum += x;
    EXPECT_NEAR(sum, s.length(), 1e-4 * s.length());  // the quadrature agrees
    return (hi - lo) / (sum / n);
  };
  EXPECT_LT(step_spread(true), 1e-3);
  EXPECT_GT(step_spread(false), 0.5);  // the keys' own timing is far from uniform
  // Both ends stay where they are.
  p.constant_speed = true;
  const PathSpline s(p);
  EXPECT_LT((s.at(0).c2w.col(3) - p.keys[0].position).norm(), 1e-9);
  EXPECT_LT((s.at(4).c2w.col(3) - p.keys[4].position).norm(), 1e-9);
}

TEST(CameraPath, SlerpTakesTheShortWay) {
  // +170 and -170 degrees about z are 20 degrees apart through 180.
  for (bool flip_sign : {false, true}) {
    CameraPath p;
    CameraKey a, b;
    a.rotation = axis_angle(170, Eigen::Vector3d::UnitZ());
    b.rotation = axis_angle(-170, Eigen::Vector3d::UnitZ());
    if (flip_sign) b.rotation.coeffs() = -b.rotation.coeffs();  // the same rotation
    b.time = 1;
    b.position = Eigen::Vector3d(1, 0, 0);
    p.keys = {a, b};
    const PathSpline s(p);
    const Eigen::Matrix3d mid = s.at(0.5).c2w.leftCols<3>();
    EXPECT_LT(rotation_distance(mid, axis_angle(180, Eigen::Vector3d::UnitZ()).toRotationMatrix()), 1e-9) << flip_sign;
    // Never further than 10 degrees from either end on the way.
    for (double t = 0; t <= 1.0; t += 0.05) {
      const Eigen::Matrix3d r = s.at(t).c2w.leftCols<3>();
      EXPECT_LT(rotation_distance(r, a.rotation.toRotationMatrix()), 20.0 * kPi / 180 + 1e-9);
    }
  }
}

TEST(CameraPath, OrbitLooksAtTheCentre) {
  OrbitOptions o;
  o.centre = Eigen::Vector3d(0.3, -0.2, 0.1);
  o.radius = 3.5;
  o.elevation_deg = 30;
  o.keys = 24;
  const CameraPath p = orbit_path(o);
  EXPECT_TRUE(p.loop);
  const PathSpline s(p);
  for (int i = 0; i < 97; ++i) {
    const double t = p.duration() * i / 97.0;
    const CameraSample c = s.at(t);
    const Eigen::Vector3d eye = c.c2w.col(3), forward = -c.c2w.col(2);
    const Eigen::Vector3d to_centre = (o.centre - eye).normalized();
    EXPECT_LT(std::acos(std::clamp(forward.dot(to_centre), -1.0, 1.0)), 2e-3) << t;
    EXPECT_NEAR((eye - o.centre).norm(), o.radius, 2e-3 * o.radius) << t;
    // Elevation: height above the centre.
    EXPECT_NEAR(eye.z() - o.centre.z(), o.radius * std::sin(30 * kPi / 180), 2e-3 * o.radius) << t;
    // The image's up is on the world-up side (no roll).
    EXPECT_NEAR(c.c2w.col(0).z(), 0.0, 1e-3);
    EXPECT_GT(c.c2w.col(1).z(), 0.0);
  }
  // Keys are exact.
  for (const CameraKey& k : p.keys) {
    const Eigen::Vector3d forward = -(k.rotation.toRotationMatrix().col(2));
    EXPECT_LT((forward - (o.centre - k.position).normalized()).norm(), 1e-12);
  }
}

TEST(CameraPath, SpiralAroundTheMeanCameraLooksAtTheFocus) {
  std::vector<Pose> cams;
  for (int i = 0; i < 9; ++i)
    cams.push_back(look_at_pose(Eigen::Vector3d(0.2 * (i % 3) - 0.2, 0.2 * (i / 3) - 0.2, 4), Eigen::Vector3d(0, 0, 0),
                                Eigen::Vector3d(0, 1, 0)));
  SpiralOptions o;
  o.focus = Eigen::Vector3d(0, 0, 0);
  const CameraPath p = spiral_path(cams, o);
  EXPECT_TRUE(p.loop);
  EXPECT_EQ(int(p.keys.size()), o.rotations * o.keys_per_rotation);
  for (const CameraKey& k : p.keys) {
    EXPECT_LT(std::abs(k.position.x()), 0.25);
    EXPECT_LT(std::abs(k.position.y()), 0.25);
    EXPECT_NEAR(k.position.z(), 4.0, 0.25);
    const Eigen::Vector3d forward = -(k.rotation.toRotationMatrix().col(2));
    EXPECT_LT((forward - (Eigen::Vector3d(0, 0, 0) - k.position).normalized()).norm(), 1e-9);
  }
  // It moves: the spread of the key positions is comparable to the cameras'.
  double max_r = 0;
  for (const CameraKey& k : p.keys) max_r = std::max(max_r, std::hypot(k.position.x(), k.position.y()));
  EXPECT_GT(max_r, 0.15);
}

TEST(CameraPath, TrainingCameraChainVisitsNeighboursInOrder) {
  // Cameras on a line, shuffled: the chain walks the line from one end.
  std::vector<Pose> cams;
  const int order[] = {3, 0, 5, 1, 4, 2};
  for (int i : order)
    cams.push_back(look_at_pose(Eigen::Vector3d(i, 0, 2), Eigen::Vector3d(i, 0, 0), Eigen::Vector3d(0, 1, 0)));
  TrainPathOptions o;
  o.duration = 5;
  const CameraPath p = training_cameras_path(cams, {}, o);
  ASSERT_EQ(p.keys.size(), 6u);
  const double first = p.keys[0].position.x();
  EXPECT_TRUE(first == 0 || first == 5);
  for (size_t i = 1; i < p.keys.size(); ++i) {
    EXPECT_NEAR(std::abs(p.keys[i].position.x() - p.keys[i - 1].position.x()), 1.0, 1e-12);
    EXPECT_NEAR(p.keys[i].time, double(i), 1e-9);  // equal steps -> equal times
  }
  o.max_keys = 3;
  EXPECT_EQ(training_cameras_path(cams, {}, o).keys.size(), 3u);
}

TEST(CameraPath, SampleIntrinsicsFollowTheVerticalFov) {
  CameraSample s;
  s.fov_y = 2 * std::atan(0.5);  // half height = focal / 2
  const Intrinsics k = s.intrinsics(300, 200);
  EXPECT_NEAR(k.fy, 200, 1e-9);
  EXPECT_NEAR(k.fx, 200, 1e-9);
  EXPECT_NEAR(k.cx, 150, 1e-12);
  EXPECT_NEAR(k.cy, 100, 1e-12);
}

}  // namespace
}  // namespace pleno
