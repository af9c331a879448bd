// The viewer's camera (ui/camera_controller.h): orbit keeps the distance to the target, zoom
// and pan, fly moves along the view direction at its speed, snapped dataset poses.
#include <gtest/gtest.h>

#include <cmath>

#include "ui/camera_controller.h"

namespace pleno::ui {
namespace {

CameraController home() {
  CameraController c;
  c.set_home(Eigen::Vector3d(0, 0, 0), 4.0, Eigen::Vector3d(0, 0, 1));
  return c;
}

double distance(const CameraController& c) { return (c.state().eye - c.state().target).norm(); }

CameraInput drag(float dx, float dy, bool rotate) {
  CameraInput in;
  in.hovered = true;
  in.mouse_delta = Eigen::Vector2f(dx, dy);
  in.drag_rotate = rotate;
  in.drag_pan = !rotate;
  in.viewport_height = 800;
  return in;
}

TEST(CameraController, HomeLooksAtTheCentreFromTheDistance) {
  const CameraController c = home();
  EXPECT_NEAR(distance(c), 4.0, 1e-12);
  EXPECT_NEAR((c.forward() - (c.state().target - c.state().eye).normalized()).norm(), 0, 1e-12);
  // 0.5 rad above the horizon.
  EXPECT_NEAR(std::asin((c.state().eye - c.state().target).normalized().z()), 0.5, 1e-12);
}

TEST(CameraController, PoseIsOrthonormalWithMinusZForward) {
  const CameraController c = home();
  const Pose p = c.pose();
  const Eigen::Matrix3d r = p.block<3, 3>(0, 0);
  EXPECT_NEAR((r.transpose() * r - Eigen::Matrix3d::Identity()).norm(), 0, 1e-12);
  EXPECT_NEAR(r.determinant(), 1.0, 1e-12);
  EXPECT_NEAR((-p.col(2) - c.forward()).norm(), 0, 1e-12);
  EXPECT_NEAR((p.col(3) - c.state().eye).norm(), 0, 1e-12);
  EXPECT_GT(p.col(1).z(), 0);  // camera up points to the world's up side
}

TEST(CameraController, OrbitKeepsTheDistanceAndTheTarget) {
  CameraController c = home();
  const Eigen::Vector3d target = c.state().target, eye0 = c.state().eye;
  EXPECT_TRUE(c.update(drag(120, -40, true)));
  EXPECT_NEAR(distance(c), 4.0, 1e-9);
  EXPECT_NEAR((c.state().target - target).norm(), 0, 1e-12);
  EXPECT_GT((c.state().eye - eye0).norm(), 0.1);
  // Dragging right moves the eye left: the scene turns right (yaw -120 * 0.006 rad).
  const double yaw0 = std::atan2(eye0.y(), eye0.x()), yaw1 = std::atan2(c.state().eye.y(), c.state().eye.x());
  EXPECT_NEAR(yaw1 - yaw0, -120 * 0.006, 1e-9);
}

TEST(CameraController, OrbitPitchStopsShortOfThePole) {
  CameraController c = home();
  c.update(drag(0, 5000, true));
  const double elevation = std::asin((c.state().eye - c.state().target).normalized().z());
  EXPECT_NEAR(std::abs(elevation), 1.55, 1e-9);
  EXPECT_NEAR(distance(c), 4.0, 1e-9);
}

TEST(CameraController, NoMouseMotionIsNoChange) {
  CameraController c = home();
  EXPECT_FALSE(c.update(drag(0, 0, true)));
  CameraInput idle;
  EXPECT_FALSE(c.update(idle));
}

TEST(CameraController, WheelZoomsTowardTheTarget) {
  CameraController c = home();
  CameraInput in;
  in.hovered = true;
  in.wheel = 2;
  EXPECT_TRUE(c.update(in));
  EXPECT_NEAR(distance(c), 4.0 * 0.88 * 0.88, 1e-9);
  in.hovered = false;  // over a panel: the wheel is the panel's
  EXPECT_FALSE(c.update(in));
  EXPECT_NEAR(distance(c), 4.0 * 0.88 * 0.88, 1e-9);
}

TEST(CameraController, PanMovesEyeAndTargetTogether) {
  CameraController c = home();
  const Eigen::Vector3d off = c.state().eye - c.state().target;
  const Eigen::Vector3d right = c.pose().col(0);
  c.update(drag(-100, 0, false));
  EXPECT_NEAR(((c.state().eye - c.state().target) - off).norm(), 0, 1e-12);
  // 100 px to the left drags the scene left: the camera moves right by 100 px at the target.
  const double per_pixel = 2 * 4.0 * std::tan(0.5 * c.state().fov_y) / 800;
  EXPECT_NEAR((c.state().target - right * 100 * per_pixel).norm(), 0, 1e-9);
}

TEST(CameraController, FlyMovesAlongTheViewDirectionAtItsSpeed) {
  CameraController c = home();
  c.set_fly(true);
  const Eigen::Vector3d eye0 = c.state().eye, f = c.forward();
  CameraInput in;
  in.forward = true;
  in.dt = 0.05;
  EXPECT_TRUE(c.update(in));
  EXPECT_NEAR((c.state().eye - (eye0 + f * 1.0 * 0.05)).norm(), 0, 1e-12);
  EXPECT_NEAR((c.forward() - f).norm(), 0, 1e-12);  // the direction stays
  // Shift: four times faster; a long frame moves at most 0.1 s worth.
  const Eigen::Vector3d eye1 = c.state().eye;
  in.fast = true;
  in.dt = 1.0;
  c.update(in);
  EXPECT_NEAR((c.state().eye - eye1).norm(), 4.0 * 0.1, 1e-12);
}

TEST(CameraController, FlyStrafesAndRisesAndWheelSetsTheSpeed) {
  CameraController c = home();
  c.set_fly(true);
  CameraInput wheel;
  wheel.hovered = true;
  wheel.wheel = 1;
  EXPECT_FALSE(c.update(wheel));  // speed only, the camera stays
  EXPECT_NEAR(c.state().fly_speed, 1.25, 1e-12);
  const Eigen::Vector3d eye0 = c.state().eye, right = c.pose().col(0);
  CameraInput in;
  in.right = true;
  in.dt = 0.1;
  c.update(in);
  EXPECT_NEAR((c.state().eye - (eye0 + right * 1.25 * 0.1)).norm(), 0, 1e-12);
  const Eigen::Vector3d eye1 = c.state().eye;
  in.right = false;
  in.up = true;
  c.update(in);
  EXPECT_NEAR((c.state().eye - (eye1 + Eigen::Vector3d(0, 0, 1.25 * 0.1))).norm(), 0, 1e-12);
}

TEST(CameraController, FlyLookTurnsAboutTheEye) {
  CameraController c = home();
  c.set_fly(true);
  const Eigen::Vector3d eye = c.state().eye;
  c.update(drag(50, 20, true));
  EXPECT_NEAR((c.state().eye - eye).norm(), 0, 1e-12);
  EXPECT_NEAR(distance(c), 4.0, 1e-9);
}

TEST(CameraController, SnappedPoseIsExactUntilTheUserMoves) {
  CameraController c = home();
  Pose p = Pose::Identity();
  p.block<3, 3>(0, 0) = Eigen::AngleAxisd(0.3, Eigen::Vector3d(0.2, 1, 0.1).normalized()).toRotationMatrix();
  p.col(3) = Eigen::Vector3d(1, 2, 3);
  Intrinsics in;
  in.width = 200;
  in.height = 100;
  in.fx = in.fy = 150;
  in.cx = 100;
  in.cy = 50;
  c.snap_to(p, in);
  EXPECT_TRUE(c.snapped());
  EXPECT_EQ(c.pose(), p);
  const Intrinsics half = c.intrinsics(100, 50);
  EXPECT_DOUBLE_EQ(half.fx, 75);
  EXPECT_DOUBLE_EQ(half.cy, 25);
  c.unsnap();
  EXPECT_FALSE(c.snapped());
  EXPECT_NEAR((c.state().eye - p.col(3)).norm(), 0, 1e-12);  // same place, same direction
  EXPECT_NEAR((c.forward() - (-p.col(2))).norm(), 0, 1e-12);
  EXPECT_NEAR(c.state().fov_y, 2 * std::atan(0.5 * 100 / 150.0), 1e-12);
}

TEST(CameraController, FovIsClampedAndResetGoesHome) {
  CameraController c = home();
  c.set_fov(10.0);
  EXPECT_DOUBLE_EQ(c.state().fov_y, 2.6);
  c.set_pose(Eigen::Vector3d(5, 5, 5), Eigen::Vector3d(1, 0, 0));
  c.reset();
  EXPECT_NEAR(distance(c), 4.0, 1e-12);
  EXPECT_NEAR(c.state().target.norm(), 0, 1e-12);
}

}  // namespace
}  // namespace pleno::ui
