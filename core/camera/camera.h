#pragma once
// Camera models shared by datasets, the renderer and the viewer.
//
// Conventions:
// - Pixel (i, j) covers [i, i+1) x [j, j+1); its centre is (i + 0.5, j + 0.5). Row 0 is the top.
// - Camera-to-world matrices are stored in the OpenGL convention (Blender, instant-ngp): the
//   camera looks down -z, +y is up, +x is right. OpenCV/COLMAP poses (+z forward, +y down) are
//   converted on load with opencv_to_opengl().
// - Lens models act on normalised image coordinates of the OpenCV camera frame (+x right,
//   +y down, +z forward): (x, y) = (X / Z, Y / Z); pixel = (fx x' + cx, fy y' + cy) where (x', y')
//   are the distorted coordinates. The OpenGL camera direction of pixel (u, v) is the OpenCV one
//   with y and z negated, so both conventions give the same world ray for the same pose.
#include <Eigen/Core>
#include <cmath>

namespace pleno {

enum class CameraModel {
  kPinhole,  // no distortion
  // Radial-tangential, polynomial radial part (nerfstudio / instant-ngp transforms.json "k1..k4,
  // p1, p2"), with r^2 = x^2 + y^2:
  //   radial = 1 + k1 r^2 + k2 r^4 + k3 r^6 + k4 r^8
  //   x' = x radial + 2 p1 x y + p2 (r^2 + 2 x^2)
  //   y' = y radial + p1 (r^2 + 2 y^2) + 2 p2 x y
  // NOTE: this k4 is NOT OpenCV's k4. OpenCV's 8-coefficient model puts k4, k5, k6 in a rational
  // denominator (1 + k4 r^2 + k5 r^4 + k6 r^6); COLMAP OPENCV (k1, k2, p1, p2) and OpenCV with
  // k3 only map here exactly; a FULL_OPENCV/rational camera with non-zero k4..k6 does not.
  kOpenCV,
  // Equidistant fisheye (OpenCV fisheye / COLMAP OPENCV_FISHEYE), theta = angle from the axis:
  //   theta_d = theta (1 + k1 theta^2 + k2 theta^4 + k3 theta^6 + k4 theta^8)
  //   (x', y') = theta_d (x, y) / r     (p1, p2 unused)
  kFisheye,
};

struct Distortion {
  double k1 = 0, k2 = 0, k3 = 0, k4 = 0, p1 = 0, p2 = 0;
  bool is_zero() const { return k1 == 0 && k2 == 0 && k3 == 0 && k4 == 0 && p1 == 0 && p2 == 0; }
};

struct Intrinsics {
  int width = 0, height = 0;  // pixels
  double fx = 0, fy = 0;      // focal lengths, pixels
  double cx = 0, cy = 0;      // principal point, pixels (image centre = width / 2, height / 2)
  CameraModel model = CameraModel::kPinhole;
  Distortion distortion;
};

// Rigid camera-to-world transform [R | t], OpenGL camera axes, world units.
using Pose = Eigen::Matrix<double, 3, 4>;

// Flips the y and z camera axes: an OpenCV camera-to-world pose becomes an OpenGL one (and back).
inline Pose opencv_to_opengl(const Pose& c2w) {
  Pose out = c2w;
  out.col(1) = -c2w.col(1);
  out.col(2) = -c2w.col(2);
  return out;
}

// Pose conventions a dataset may store. Pleno keeps OpenGL internally.
enum class PoseConvention {
  kOpenGL,  // -z forward, +y up, +x right (Blender, instant-ngp, nerfstudio)
  kOpenCV,  // +z forward, +y down, +x right (COLMAP, OpenCV)
};

// Converts a camera-to-world pose given in `from` to Pleno's OpenGL convention.
inline Pose to_opengl(const Pose& c2w, PoseConvention from) {
  return from == PoseConvention::kOpenGL ? c2w : opencv_to_opengl(c2w);
}

// Undistortion (distorted -> undistorted coordinates) is solved by Newton iteration and stops
// when the residual |distort(x) - x_d| (normalised image units, resp. radians for the fisheye
// angle) is below kUndistortTolerance, i.e. ~1e-9 pixel at a focal length of 1000 px, or after
// kUndistortMaxIterations. Valid inputs lie where the distortion is monotone (inside the
// calibrated field of view); outside it the result is the last iterate and `converged` is false.
inline constexpr double kUndistortTolerance = 1e-12;
inline constexpr int kUndistortMaxIterations = 50;

struct UndistortResult {
  Eigen::Vector2d point{0, 0};  // undistorted normalised coordinates (x, y), resp. (theta, 0) for the fisheye angle
  bool converged = false;
  int iterations = 0;
};

// Radial-tangential model (CameraModel::kOpenCV) on normalised coordinates.
Eigen::Vector2d distort_opencv(const Distortion& k, const Eigen::Vector2d& undistorted);
// d distort / d (x, y), column-major 2x2.
Eigen::Matrix2d distort_opencv_jacobian(const Distortion& k, const Eigen::Vector2d& undistorted);
UndistortResult undistort_opencv(const Distortion& k, const Eigen::Vector2d& distorted);

// Fisheye angle map theta -> theta_d (radians) and its inverse (result in point.x()).
double distort_fisheye_angle(const Distortion& k, double theta);
UndistortResult undistort_fisheye_angle(const Distortion& k, double theta_d);

// Unit direction of the ray through continuous pixel coordinates (px, py) in the OpenCV camera
// frame. Pixel (i, j)'s centre is (i + 0.5, j + 0.5). `converged` (optional) reports whether
// the undistortion met kUndistortTolerance.
Eigen::Vector3d pixel_to_camera_direction_opencv(const Intrinsics& intr, const Eigen::Vector2d& pixel,
                                                 bool* converged = nullptr);
// Same direction in the OpenGL camera frame (y and z negated).
inline Eigen::Vector3d pixel_to_camera_direction(const Intrinsics& intr, const Eigen::Vector2d& pixel,
                                                 bool* converged = nullptr) {
  Eigen::Vector3d d = pixel_to_camera_direction_opencv(intr, pixel, converged);
  return {d.x(), -d.y(), -d.z()};
}
// Projects an OpenCV camera-frame point/direction to continuous pixel coordinates (forward
// distortion). Returns false when it has no image (behind a perspective camera; at theta >= pi
// for the fisheye).
bool camera_to_pixel_opencv(const Intrinsics& intr, const Eigen::Vector3d& p_cam, Eigen::Vector2d* pixel);

// Focal length in pixels from a horizontal field of view (radians), as camera_angle_x.
inline double focal_from_fov(double fov_radians, int pixels) {
  return 0.5 * pixels / std::tan(0.5 * fov_radians);
}

}  // namespace pleno
