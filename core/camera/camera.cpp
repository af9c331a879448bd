#include "core/camera/camera.h"

#include <Eigen/LU>
#include <cmath>

namespace pleno {

namespace {

// radial(r^2) = 1 + k1 r^2 + k2 r^4 + k3 r^6 + k4 r^8 and its derivative with respect to r^2.
inline double radial(const Distortion& k, double r2) {
  return 1.0 + r2 * (k.k1 + r2 * (k.k2 + r2 * (k.k3 + r2 * k.k4)));
}
inline double radial_d_r2(const Distortion& k, double r2) {
  return k.k1 + r2 * (2.0 * k.k2 + r2 * (3.0 * k.k3 + r2 * 4.0 * k.k4));
}

}  // namespace

Eigen::Vector2d distort_opencv(const Distortion& k, const Eigen::Vector2d& u) {
  const double x = u.x(), y = u.y();
  const double r2 = x * x + y * y;
  const double rad = radial(k, r2);
  return {x * rad + 2.0 * k.p1 * x * y + k.p2 * (r2 + 2.0 * x * x),
          y * rad + k.p1 * (r2 + 2.0 * y * y) + 2.0 * k.p2 * x * y};
}

Eigen::Matrix2d distort_opencv_jacobian(const Distortion& k, const Eigen::Vector2d& u) {
  const double x = u.x(), y = u.y();
  const double r2 = x * x + y * y;
  const double rad = radial(k, r2);
  const double drad = radial_d_r2(k, r2);  // d radial / d r^2
  Eigen::Matrix2d j;
  j(0, 0) = rad + 2.0 * x * x * drad + 2.0 * k.p1 * y + 6.0 * k.p2 * x;
  j(0, 1) = 2.0 * x * y * drad + 2.0 * k.p1 * x + 2.0 * k.p2 * y;
  j(1, 0) = 2.0 * x * y * drad + 2.0 * k.p1 * x + 2.0 * k.p2 * y;
  j(1, 1) = rad + 2.0 * y * y * drad + 6.0 * k.p1 * y + 2.0 * k.p2 * x;
  return j;
}

UndistortResult undistort_opencv(const Distortion& k, const Eigen::Vector2d& distorted) {
  UndistortResult res;
  Eigen::Vector2d x = distorted;  // distortion is a small perturbation of the identity near the axis
  if (k.is_zero()) {
    res.point = x;
    res.converged = true;
    return res;
  }
  Eigen::Vector2d r = distort_opencv(k, x) - distorted;
  double err = r.norm();
  for (int it = 0; it < kUndistortMaxIterations; ++it) {
    if (err < kUndistortTolerance) {
      res.converged = true;
      break;
    }
    res.iterations = it + 1;
    const Eigen::Matrix2d j = distort_opencv_jacobian(k, x);
    const double det = j.determinant();
    // Newton step; where the Jacobian is singular fall back to the fixed-point step x -= r.
    Eigen::Vector2d step = std::abs(det) > 1e-12 ? Eigen::Vector2d(j.inverse() * r) : r;
    // Backtracking keeps the residual decreasing when the full step overshoots.
    double scale = 1.0;
    Eigen::Vector2d x_new, r_new;
    double err_new = err;
    for (int b = 0; b < 30; ++b) {
      x_new = x - scale * step;
      r_new = distort_opencv(k, x_new) - distorted;
      err_new = r_new.norm();
      if (err_new < err) break;
      scale *= 0.5;
    }
    if (!(err_new < err)) break;  // no progress possible: report the last iterate
    x = x_new;
    r = r_new;
    err = err_new;
  }
  if (err < kUndistortTolerance) res.converged = true;
  res.point = x;
  return res;
}

double distort_fisheye_angle(const Distortion& k, double theta) {
  const double t2 = theta * theta;
  return theta * (1.0 + t2 * (k.k1 + t2 * (k.k2 + t2 * (k.k3 + t2 * k.k4))));
}

UndistortResult undistort_fisheye_angle(const Distortion& k, double theta_d) {
  UndistortResult res;
  double theta = theta_d;
  double r = distort_fisheye_angle(k, theta) - theta_d;
  for (int it = 0; it < kUndistortMaxIterations; ++it) {
    if (std::abs(r) < kUndistortTolerance) break;
    res.iterations = it + 1;
    const double t2 = theta * theta;
    const double d = 1.0 + t2 * (3.0 * k.k1 + t2 * (5.0 * k.k2 + t2 * (7.0 * k.k3 + t2 * 9.0 * k.k4)));
    const double step = std::abs(d) > 1e-12 ? r / d : r;
    double scale = 1.0, theta_new = theta, r_new = r;
    for (int b = 0; b < 30; ++b) {
      theta_new = theta - scale * step;
      r_new = distort_fisheye_angle(k, theta_new) - theta_d;
      if (std::abs(r_new) < std::abs(r)) break;
      scale *= 0.5;
    }
    if (!(std::abs(r_new) < std::abs(r))) break;
    theta = theta_new;
    r = r_new;
  }
  res.converged = std::abs(r) < kUndistortTolerance;
  res.point = {theta, 0.0};
  return res;
}

Eigen::Vector3d pixel_to_camera_direction_opencv(const Intrinsics& intr, const Eigen::Vector2d& pixel,
                                                 bool* converged) {
  const Eigen::Vector2d xd((pixel.x() - intr.cx) / intr.fx, (pixel.y() - intr.cy) / intr.fy);
  bool ok = true;
  Eigen::Vector3d dir;
  switch (intr.model) {
    case CameraModel::kPinhole:
      dir = Eigen::Vector3d(xd.x(), xd.y(), 1.0);
      break;
    case CameraModel::kOpenCV: {
      const UndistortResult u = undistort_opencv(intr.distortion, xd);
      ok = u.converged;
      dir = Eigen::Vector3d(u.point.x(), u.point.y(), 1.0);
      break;
    }
    case CameraModel::kFisheye: {
      const double rd = xd.norm();
      if (rd == 0.0) {
        dir = Eigen::Vector3d(0, 0, 1);
        break;
      }
      const UndistortResult u = undistort_fisheye_angle(intr.distortion, rd);
      ok = u.converged;
      const double theta = u.point.x();
      const double s = std::sin(theta) / rd;
      dir = Eigen::Vector3d(s * xd.x(), s * xd.y(), std::cos(theta));
      break;
    }
  }
  if (converged) *converged = ok;
  return dir.normalized();
}

bool camera_to_pixel_opencv(const Intrinsics& intr, const Eigen::Vector3d& p, Eigen::Vector2d* pixel) {
  Eigen::Vector2d xd;
  if (intr.model == CameraModel::kFisheye) {
    const double r = std::hypot(p.x(), p.y());
    const double theta = std::atan2(r, p.z());  // [0, pi]
    if (r == 0.0) {
      if (p.z() <= 0.0) return false;
      xd = Eigen::Vector2d(0, 0);
    } else {
      if (theta >= M_PI) return false;
      const double td = distort_fisheye_angle(intr.distortion, theta);
      xd = Eigen::Vector2d(td * p.x() / r, td * p.y() / r);
    }
  } else {
    if (!(p.z() > 0.0)) return false;
    xd = Eigen::Vector2d(p.x() / p.z(), p.y() / p.z());
    if (intr.model == CameraModel::kOpenCV) xd = distort_opencv(intr.distortion, xd);
  }
  *pixel = Eigen::Vector2d(intr.fx * xd.x() + intr.cx, intr.fy * xd.y() + intr.cy);
  return true;
}

}  // namespace pleno
