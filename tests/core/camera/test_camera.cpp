// Camera models: pixel centres, conventions, and distortion round trips in both directions.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <random>

#include "core/camera/camera.h"

namespace pleno {
namespace {

Intrinsics make_intrinsics(CameraModel model, const Distortion& k) {
  Intrinsics in;
  in.width = 640;
  in.height = 480;
  in.fx = 500;
  in.fy = 510;
  in.cx = 321.5;
  in.cy = 238.25;
  in.model = model;
  in.distortion = k;
  return in;
}

TEST(Camera, PinholePrincipalPointLooksDownTheAxis) {
  Intrinsics in = make_intrinsics(CameraModel::kPinhole, {});
  Eigen::Vector3d d = pixel_to_camera_direction(in, {in.cx, in.cy});
  EXPECT_NEAR(d.x(), 0, 1e-15);
  EXPECT_NEAR(d.y(), 0, 1e-15);
  EXPECT_DOUBLE_EQ(d.z(), -1.0);  // OpenGL: -z forward
  Eigen::Vector3d dcv = pixel_to_camera_direction_opencv(in, {in.cx, in.cy});
  EXPECT_DOUBLE_EQ(dcv.z(), 1.0);  // OpenCV: +z forward
}

TEST(Camera, PixelRightAndDownMapToCameraAxes) {
  Intrinsics in = make_intrinsics(CameraModel::kPinhole, {});
  // A pixel to the right of and below the principal point: +x right in both; +y down in OpenCV, so
  // the OpenGL direction has y < 0.
  Eigen::Vector3d cv = pixel_to_camera_direction_opencv(in, {in.cx + 100, in.cy + 50});
  Eigen::Vector3d gl = pixel_to_camera_direction(in, {in.cx + 100, in.cy + 50});
  EXPECT_GT(cv.x(), 0);
  EXPECT_GT(cv.y(), 0);
  EXPECT_GT(gl.x(), 0);
  EXPECT_LT(gl.y(), 0);
  EXPECT_NEAR(cv.norm(), 1.0, 1e-15);
  EXPECT_NEAR(cv.x() / cv.z(), 100.0 / in.fx, 1e-15);
  EXPECT_NEAR(cv.y() / cv.z(), 50.0 / in.fy, 1e-15);
}

TEST(Camera, OpenCvToOpenGlIsAnInvolutionAndKeepsTheCentre) {
  Pose p = Pose::Zero();
  p.block<3, 3>(0, 0) = Eigen::AngleAxisd(0.3, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  p.col(3) = Eigen::Vector3d(1, -2, 3);
  Pose q = to_opengl(p, PoseConvention::kOpenCV);
  EXPECT_TRUE(opencv_to_opengl(q).isApprox(p));
  EXPECT_TRUE(q.col(3).isApprox(p.col(3)));
  EXPECT_TRUE(to_opengl(p, PoseConvention::kOpenGL).isApprox(p));
  // The forward axis: OpenCV +z column equals OpenGL -z column.
  EXPECT_TRUE(q.col(2).isApprox(-p.col(2)));
}

struct LensCase {
  CameraModel model;
  Distortion k;
};

class LensRoundTrip : public ::testing::TestWithParam<LensCase> {};

// pixel -> direction -> pixel (undistort then distort) and direction -> pixel -> direction
// (distort then undistort), over the whole image.
TEST_P(LensRoundTrip, BothDirectionsWithinTolerance) {
  const LensCase c = GetParam();
  Intrinsics in = make_intrinsics(c.model, c.k);
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> ux(0, in.width), uy(0, in.height);
  for (int i = 0; i < 2000; ++i) {
    Eigen::Vector2d px(ux(rng), uy(rng));
    bool ok = false;
    Eigen::Vector3d d = pixel_to_camera_direction_opencv(in, px, &ok);
    ASSERT_TRUE(ok) << px.transpose();
    EXPECT_NEAR(d.norm(), 1.0, 1e-14);
    Eigen::Vector2d back;
    ASSERT_TRUE(camera_to_pixel_opencv(in, d, &back));
    EXPECT_NEAR((back - px).norm(), 0.0, 1e-7) << px.transpose();  // 1e-12 normalised * 500 px + rounding
  }
  // Direction first: directions inside the field of view.
  std::uniform_real_distribution<double> ang(-0.5, 0.5);
  for (int i = 0; i < 2000; ++i) {
    Eigen::Vector3d d(ang(rng), ang(rng), 1.0);
    d.normalize();
    Eigen::Vector2d px;
    ASSERT_TRUE(camera_to_pixel_opencv(in, d, &px));
    bool ok = false;
    Eigen::Vector3d back = pixel_to_camera_direction_opencv(in, px, &ok);
    ASSERT_TRUE(ok);
    EXPECT_NEAR((back - d).norm(), 0.0, 1e-10);
  }
}

INSTANTIATE_TEST_SUITE_P(Models, LensRoundTrip,
                         ::testing::Values(LensCase{CameraModel::kPinhole, {}},
                                           LensCase{CameraModel::kOpenCV, {-0.28, 0.07, 0, 0, 1e-3, -5e-4}},
                                           LensCase{CameraModel::kOpenCV, {0.1, -0.02, 0.003, -1e-4, 2e-4, 3e-4}},
                                           LensCase{CameraModel::kFisheye, {0.05, -0.01, 0.002, -1e-4, 0, 0}},
                                           LensCase{CameraModel::kFisheye, {}}));

TEST(Camera, OpenCvDistortionJacobianMatchesFiniteDifferences) {
  Distortion k{-0.2, 0.05, 0.01, -0.002, 1e-3, -2e-3};
  Eigen::Vector2d x(0.3, -0.2);
  Eigen::Matrix2d j = distort_opencv_jacobian(k, x);
  const double h = 1e-6;
  for (int a = 0; a < 2; ++a) {
    Eigen::Vector2d e = Eigen::Vector2d::Zero();
    e[a] = h;
    Eigen::Vector2d fd = (distort_opencv(k, x + e) - distort_opencv(k, x - e)) / (2 * h);
    EXPECT_NEAR((j.col(a) - fd).norm(), 0.0, 1e-9);
  }
}

TEST(Camera, UndistortConvergesToStatedTolerance) {
  Distortion k{-0.28, 0.07, 0, 0, 1e-3, -5e-4};
  Eigen::Vector2d u(0.4, -0.3);
  Eigen::Vector2d d = distort_opencv(k, u);
  UndistortResult r = undistort_opencv(k, d);
  EXPECT_TRUE(r.converged);
  EXPECT_LT((distort_opencv(k, r.point) - d).norm(), kUndistortTolerance);
  EXPECT_LT((r.point - u).norm(), 1e-11);
  EXPECT_LE(r.iterations, 10);  // Newton: quadratic convergence
}

TEST(Camera, FisheyeBeyondNinetyDegrees) {
  Intrinsics in = make_intrinsics(CameraModel::kFisheye, {});
  // Equidistant: theta = r_d, so a pixel at r = fx * 1.8 rad looks 1.8 rad off axis (behind the image plane).
  Intrinsics sq = in;
  sq.fy = sq.fx;
  Eigen::Vector3d d = pixel_to_camera_direction_opencv(sq, {sq.cx + sq.fx * 1.8, sq.cy});
  EXPECT_NEAR(std::acos(d.z()), 1.8, 1e-12);
  EXPECT_LT(d.z(), 0);
  Eigen::Vector2d back;
  ASSERT_TRUE(camera_to_pixel_opencv(sq, d, &back));
  EXPECT_NEAR(back.x(), sq.cx + sq.fx * 1.8, 1e-9);
}

TEST(Camera, PerspectiveBehindCameraHasNoImage) {
  Intrinsics in = make_intrinsics(CameraModel::kOpenCV, {0.1, 0, 0, 0, 0, 0});
  Eigen::Vector2d px;
  EXPECT_FALSE(camera_to_pixel_opencv(in, {0, 0, -1}, &px));
  EXPECT_FALSE(camera_to_pixel_opencv(in, {1, 0, 0}, &px));
}

}  // namespace
}  // namespace pleno
