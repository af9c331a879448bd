#include "ui/camera_controller.h"

#include <algorithm>
#include <cmath>

namespace pleno::ui {

namespace {
constexpr double kRotateSpeed = 0.006;      // radians per pixel
constexpr double kMaxPitch = 1.55;          // just under 90 degrees: the up vector stays defined
constexpr double kZoomPerNotch = 0.88;
constexpr double kSpeedPerNotch = 1.25;
constexpr double kMinDistance = 0.05;

// Orthonormal basis (e1, e2, up) with up the world up.
void basis(const Eigen::Vector3d& up, Eigen::Vector3d* e1, Eigen::Vector3d* e2) {
  const Eigen::Vector3d a = std::abs(up.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
  *e1 = (a - up * up.dot(a)).normalized();
  *e2 = up.cross(*e1);
}
}  // namespace

Intrinsics scale_intrinsics(const Intrinsics& in, int width, int height) {
  Intrinsics out = in;
  const double sx = double(width) / std::max(1, in.width), sy = double(height) / std::max(1, in.height);
  out.width = width;
  out.height = height;
  out.fx = in.fx * sx;
  out.cx = in.cx * sx;
  out.fy = in.fy * sy;
  out.cy = in.cy * sy;
  return out;
}

Eigen::Matrix4f projection_from_intrinsics(const Intrinsics& in, float n, float f) {
  const float w = float(in.width), h = float(in.height);
  Eigen::Matrix4f p = Eigen::Matrix4f::Zero();
  p(0, 0) = float(2 * in.fx / w);
  p(0, 2) = float(1 - 2 * in.cx / w);
  p(1, 1) = float(2 * in.fy / h);
  p(1, 2) = float(-(1 - 2 * in.cy / h));
  p(2, 2) = -(f + n) / (f - n);
  p(2, 3) = -2 * f * n / (f - n);
  p(3, 2) = -1;
  return p;
}

Eigen::Matrix4f view_from_pose(const Pose& c2w) {
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  const Eigen::Matrix3d r = c2w.block<3, 3>(0, 0);
  m.block<3, 3>(0, 0) = r.transpose();
  m.block<3, 1>(0, 3) = -r.transpose() * c2w.col(3);
  return m.cast<float>();
}

void CameraController::set_home(const Eigen::Vector3d& centre, double distance, const Eigen::Vector3d& world_up) {
  m_state.world_up = world_up.normalized();
  Eigen::Vector3d e1, e2;
  basis(m_state.world_up, &e1, &e2);
  const double elev = 0.5;
  m_home_target = centre;
  m_home_eye = centre + distance * (std::cos(elev) * (-e2) + std::sin(elev) * m_state.world_up);
  // Flying speed in proportion to the scene: the home distance in 4 seconds.
  m_state.fly_speed = std::clamp(0.25 * distance, 0.01, 100.0);
  reset();
}

void CameraController::reset() {
  m_state.target = m_home_target;
  m_state.eye = m_home_eye;
  m_state.fov_y = m_home_fov;
  m_state.snapped.reset();
  m_state.snapped_intrinsics.reset();
}

Eigen::Vector3d CameraController::forward() const {
  if (m_state.snapped) return -m_state.snapped->col(2);
  const Eigen::Vector3d f = m_state.target - m_state.eye;
  return f.norm() > 1e-12 ? Eigen::Vector3d(f.normalized()) : Eigen::Vector3d(0, 1, 0);
}

Pose CameraController::pose() const {
  if (m_state.snapped) return *m_state.snapped;
  const Eigen::Vector3d f = forward();
  Eigen::Vector3d right = f.cross(m_state.world_up);
  if (right.norm() < 1e-9) right = Eigen::Vector3d::UnitX();
  right.normalize();
  const Eigen::Vector3d up = right.cross(f);
  Pose p;
  p.col(0) = right;
  p.col(1) = up;
  p.col(2) = -f;
  p.col(3) = m_state.eye;
  return p;
}

Intrinsics CameraController::intrinsics(int width, int height) const {
  if (m_state.snapped_intrinsics) return scale_intrinsics(*m_state.snapped_intrinsics, width, height);
  Intrinsics in;
  in.width = width;
  in.height = height;
  in.fy = 0.5 * height / std::tan(0.5 * m_state.fov_y);
  in.fx = in.fy;
  in.cx = 0.5 * width;
  in.cy = 0.5 * height;
  return in;
}

void CameraController::unsnap() {
  if (!m_state.snapped) return;
  // Keep the position and viewing direction; roll goes (the orbit camera has none), the field of
  // view follows the dataset camera's vertical one.
  const Pose p = *m_state.snapped;
  const Eigen::Vector3d f = -p.col(2);
  const double dist = std::max(kMinDistance, (m_state.target - p.col(3)).dot(f));
  m_state.eye = p.col(3);
  m_state.target = m_state.eye + f * dist;
  if (m_state.snapped_intrinsics && m_state.snapped_intrinsics->fy > 0)
    m_state.fov_y = 2 * std::atan(0.5 * m_state.snapped_intrinsics->height / m_state.snapped_intrinsics->fy);
  m_state.snapped.reset();
  m_state.snapped_intrinsics.reset();
}

void CameraController::snap_to(const Pose& c2w, const Intrinsics& intrinsics) {
  m_state.snapped = c2w;
  m_state.snapped_intrinsics = intrinsics;
}

void CameraController::set_fly(bool fly) { m_state.fly = fly; }

void CameraController::set_fov(double fov_y) {
  unsnap();
  m_state.fov_y = std::clamp(fov_y, 0.1, 2.6);
}

void CameraController::set_pose(const Eigen::Vector3d& eye, const Eigen::Vector3d& target) {
  m_state.snapped.reset();
  m_state.snapped_intrinsics.reset();
  m_state.eye = eye;
  m_state.target = target;
}

void CameraController::orbit(double d_yaw, double d_pitch) {
  // Rotate the eye about the target (orbit) or the view direction about the eye (fly look).
  Eigen::Vector3d e1, e2;
  basis(m_state.world_up, &e1, &e2);
  const Eigen::Vector3d& up = m_state.world_up;
  Eigen::Vector3d off = m_state.eye - m_state.target;  // target -> eye
  const double dist = std::max(kMinDistance, off.norm());
  off /= std::max(1e-12, off.norm());
  double pitch = std::asin(std::clamp(off.dot(up), -1.0, 1.0));
  double yaw = std::atan2(off.dot(e2), off.dot(e1));
  yaw += d_yaw;
  pitch = std::clamp(pitch + d_pitch, -kMaxPitch, kMaxPitch);
  const Eigen::Vector3d dir = std::cos(pitch) * (std::cos(yaw) * e1 + std::sin(yaw) * e2) + std::sin(pitch) * up;
  if (m_state.fly)
    m_state.target = m_state.eye - dir * dist;
  else
    m_state.eye = m_state.target + dir * dist;
}

bool CameraController::update(const CameraInput& in) {
  bool changed = false;
  const Eigen::Vector2d md = in.mouse_delta.cast<double>();
  const bool mouse_moved = md.squaredNorm() > 0;
  if (in.drag_rotate && mouse_moved) {
    unsnap();
    // Orbit: dragging right turns the scene right (eye moves left). Fly: mouse look.
    const double s = m_state.fly ? -1.0 : 1.0;
    orbit(-md.x() * kRotateSpeed, s * md.y() * kRotateSpeed);
    changed = true;
  }
  if (in.drag_pan && mouse_moved) {
    unsnap();
    const Pose p = pose();
    const double dist = (m_state.target - m_state.eye).norm();
    const double per_pixel = 2 * dist * std::tan(0.5 * m_state.fov_y) / std::max(1.0f, in.viewport_height);
    const Eigen::Vector3d shift = (-md.x() * p.col(0) + md.y() * p.col(1)) * per_pixel;
    m_state.eye += shift;
    m_state.target += shift;
    changed = true;
  }
  if (in.hovered && in.wheel != 0) {
    if (m_state.fly) {
      m_state.fly_speed = std::clamp(m_state.fly_speed * std::pow(kSpeedPerNotch, in.wheel), 0.01, 100.0);
    } else {
      unsnap();
      const Eigen::Vector3d off = m_state.eye - m_state.target;
      const double dist = std::max(kMinDistance, off.norm() * std::pow(kZoomPerNotch, in.wheel));
      m_state.eye = m_state.target + off.normalized() * dist;
      changed = true;
    }
  }
  if (m_state.fly) {
    Eigen::Vector3d move(0, 0, 0);
    const Pose p = pose();
    const Eigen::Vector3d f = -p.col(2), r = p.col(0);
    if (in.forward) move += f;
    if (in.back) move -= f;
    if (in.right) move += r;
    if (in.left) move -= r;
    if (in.up) move += m_state.world_up;
    if (in.down) move -= m_state.world_up;
    if (move.squaredNorm() > 0) {
      unsnap();
      const double speed = m_state.fly_speed * (in.fast ? 4.0 : 1.0);
      const Eigen::Vector3d shift = move.normalized() * speed * std::clamp(in.dt, 0.0, 0.1);
      m_state.eye += shift;
      m_state.target += shift;
      changed = true;
    }
  }
  return changed;
}

}  // namespace pleno::ui
