#pragma once
// Camera models shared by datasets, the renderer and the viewer.
//
// Conventions:
// - Pixel (i, j) covers [i, i+1) x [j, j+1); its centre is (i + 0.5, j + 0.5). Row 0 is the top.
// - Camera-to-world matrices are stored in the OpenGL convention (Blender, instant-ngp): the
//   camera looks down -z, +y is up, +x is right. OpenCV/COLMAP poses (+z forward, +y down) are
//   converted on load with opencv_to_opengl().
#include <Eigen/Core>

namespace pleno {

enum class CameraModel {
  kPinhole,  // no distortion
  kOpenCV,   // radial-tangential: k1, k2, k3, k4 (rational-free form: 1 + k1 r^2 + k2 r^4 + k3 r^6 + k4 r^8), p1, p2
  kFisheye,  // equidistant (OpenCV fisheye): theta_d = theta (1 + k1 t^2 + k2 t^4 + k3 t^6 + k4 t^8)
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

// Focal length in pixels from a horizontal field of view (radians), as camera_angle_x.
inline double focal_from_fov(double fov_radians, int pixels) { return 0.5 * pixels / std::tan(0.5 * fov_radians); }

}  // namespace pleno
