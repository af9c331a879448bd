#pragma once
// Camera paths: keyframes (pose, vertical field of view, time) and the smooth curve through them.
// Their files are core/camera/camera_path_io.h, the paths Pleno makes camera_path_generators.h.
//
// Interpolation (PathSpline):
// - Position and field of view: cubic Hermite segments in time whose tangents are the
//   non-uniform Catmull-Rom (three-point parabola) derivatives
//     m_i = (h_i d_{i-1} + h_{i-1} d_i) / (h_{i-1} + h_i),  d_k = (p_{k+1} - p_k) / h_k,
//   so the curve passes through every key and is C1 in time at the keys. A tangent is shortened
//   to at most three times the slower of its two chord velocities (the Fritsch-Carlson bound; for
//   the field of view also zero at a local extremum), so a short segment next to a long one does
//   not overshoot or loop; both segments share it, so C1 holds. The end tangents of an open path
//   are the end chords (two keys move in a straight line at constant speed).
// - Rotation: a spherical cubic Bezier per segment (de Casteljau with slerp) with the control
//   rotations q_i exp(+h_i w_i / 3) and q_{i+1} exp(-h_i w_{i+1} / 3), where w_i is the body
//   angular velocity at key i, the same weighted three-point derivative applied to the relative
//   rotations log(q_i^-1 q_{i+1}) (each taken the short way, angle <= pi), limited as above.
//   Passes through the keys, angular velocity continuous at the keys (C1).
// - Loop: segments wrap around (the last key runs back to the first one at time
//   start + duration) and the tangents at the seam use the wrapped neighbours, so the seam is C1.
// - Constant speed: the path time is remapped through the position's arc length (Gauss-Legendre
//   quadrature of |p'(t)|, inverted by safeguarded Newton), so equal time steps cover equal
//   distances. Rotation and field of view follow the remapped time; keys are then no longer
//   reached at their own times. A path whose position does not move keeps its own timing.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <string>
#include <vector>

#include "core/camera/camera.h"

namespace pleno {

struct CameraKey {
  Eigen::Vector3d position{0, 0, 0};                            // camera centre, world units
  Eigen::Quaterniond rotation{Eigen::Quaterniond::Identity()};  // camera-to-world, OpenGL camera axes, unit
  double fov_y = 0.6911;                                        // vertical field of view, radians
  double time = 0;                                              // seconds

  Pose pose() const;
  static CameraKey from_pose(const Pose& c2w, double fov_y, double time);
};

struct CameraPath {
  std::vector<CameraKey> keys;  // times strictly increasing
  bool loop = false;
  bool constant_speed = false;
  double loop_duration = 0;  // loop only: seconds from the first key round back to it (> last - first)
  // Rendering defaults stored with the path (0 = not set).
  int width = 0, height = 0;
  double fps = 0;

  double start_time() const { return keys.empty() ? 0.0 : keys.front().time; }
  // Seconds the path lasts: loop_duration for a loop, else last - first key time.
  double duration() const;
};

// One evaluated camera.
struct CameraSample {
  Pose c2w = Pose::Identity();
  double fov_y = 0.6911;  // radians
  // Pinhole intrinsics of a width x height image at this vertical field of view, principal point
  // at the image centre, square pixels.
  Intrinsics intrinsics(int width, int height) const;
};

// Throws pleno::Error (naming `name` and the field) unless the path can be evaluated: at least one
// key, finite values, unit-normalisable rotations, fov in (0, pi), strictly increasing times, and
// a loop_duration longer than the keys' span for loops.
void validate_camera_path(const CameraPath& path, const std::string& name = "camera path");

// The smooth curve of a path (see the header comment). Immutable after construction.
class PathSpline {
 public:
  explicit PathSpline(const CameraPath& path);  // validates

  double start_time() const { return m_t0; }
  double duration() const { return m_duration; }
  // Path time t in seconds: clamped to [start, start + duration] for open paths, wrapped for
  // loops. With constant_speed, t is first remapped by arc length.
  CameraSample at(double t) const;
  // Same without the constant-speed remapping (the keys' own timing).
  CameraSample at_key_time(double t) const;
  // Arc length of the position curve, world units.
  double length() const { return m_length; }
  // Key time reached at path time t under constant speed (identity otherwise).
  double remap(double t) const;

 private:
  struct Segment {
    double t0 = 0, h = 1;
    Eigen::Vector3d p0, p1, m0, m1;         // position and tangent (per second) at both ends
    double f0 = 0, f1 = 0, g0 = 0, g1 = 0;  // fov and its tangent
    Eigen::Quaterniond q0, a, b, q1;        // spherical Bezier control rotations
  };
  int segment_of(double t) const;
  Eigen::Vector3d velocity(const Segment& s, double t) const;
  double arc_between(const Segment& s, double ta, double tb) const;

  std::vector<Segment> m_segments;
  CameraKey m_single;  // a one-key path
  bool m_loop = false, m_constant_speed = false;
  double m_t0 = 0, m_duration = 0, m_length = 0;
  // Arc length table for constant speed: m_arc_t[k] key times, m_arc_s[k] cumulative lengths.
  std::vector<double> m_arc_t, m_arc_s;
  std::vector<int> m_arc_segment;
};

// Frames a path renders into at `fps`: an open path gives round(duration * fps) + 1 frames from
// its first to its last time (both included), a loop round(duration * fps) frames (the end equals
// the start and is left out); at least 1. frame_time spreads `count` frames the same way.
int path_frame_count(const CameraPath& path, double fps);
double path_frame_time(const CameraPath& path, int index, int count);

}  // namespace pleno
