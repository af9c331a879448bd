#pragma once
// Camera paths: keyframes (pose, vertical field of view, time) and the smooth curve through them,
// their files (Pleno's own JSON, nerfstudio camera_path.json, instant-ngp base_cam.json) and
// generators (orbit, forward-facing spiral, a walk along the training cameras).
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
//
// Pleno's own file format (version 1), times in seconds, angles in degrees:
//   {
//     "format": "pleno-camera-path", "version": 1,
//     "loop": false,              // optional, default false
//     "constant_speed": false,    // optional, default false
//     "duration": 8.0,            // loop: seconds from the first key round back to it (required
//                                 // when "loop" is true); open paths: ignored (last - first time)
//     "render": {"width": 640, "height": 480, "fps": 30},   // optional defaults for rendering
//     "keyframes": [
//       {"time": 0.0, "position": [x, y, z],
//        "rotation_wxyz": [w, x, y, z],  // camera-to-world rotation, OpenGL camera axes
//        "fov_y_deg": 40.0}              // vertical field of view
//     ]
//   }
// Positions are Pleno world coordinates (those of the dataset the snapshot was trained on).
//
// nerfstudio camera_path.json (its viewer's export, read by ns-render): "camera_path" is the list
// of rendered frames, each {"camera_to_world": 16 numbers (4x4 row-major, OpenGL axes), "fov":
// vertical degrees, "aspect"}, with "render_width", "render_height", "fps", "seconds",
// "is_cycle"; "keyframes" hold the editable keys ({"matrix", "fov", "aspect",
// "override_transition_enabled", "override_transition_sec"} with "default_transition_sec": the
// seconds from the previous key; key 0's transition closes a cycle). Reading takes the dense
// "camera_path" frames as keys (frame i at i / fps, an open path: rendering it at the file's fps
// reproduces ns-render's frames), or the "keyframes" (times from the transitions, loop from
// "is_cycle") when asked or when "camera_path" is absent. Writing gives both: the keys and the
// path sampled at its frame times. Poses are taken as Pleno world coordinates unchanged. That is
// exact for Blender-style scenes (nerfstudio's blender parser keeps the poses); captures that
// nerfstudio re-centred and scaled (its dataparser_transforms.json) live in a different world
// than Pleno's own normalisation of the same capture.
//
// instant-ngp base_cam.json: {"path": [{"R": [x, y, z, w], "T": [x, y, z], "fov": vertical
// degrees (instant-ngp's default fov axis), "scale", "slice", "aperture_size" (older files:
// "dof")}], "time": playback position in [0, 1]}. instant-ngp stores cameras in its own "ngp
// space": from a NeRF-space (transforms.json, = Pleno world for instant-ngp and Blender datasets,
// core/data/dataset_transforms.cpp) camera-to-world [R | t] it flips the camera's y and z axes
// (OpenGL -> OpenCV), maps the centre to t * scale + offset and cycles the world axes
// (x, y, z) -> (y, z, x):
//   R_ngp = P R diag(1, -1, -1),  T_ngp = P (scale t + offset),  P (x, y, z) = (y, z, x),
// with the dataset's scale and offset (instant-ngp defaults 0.33 and 0.5, NgpSpace). Reading
// applies the inverse. Keys get uniform times (seconds_per_key apart); "scale", "slice" and the
// aperture are ignored on reading and written as 1, 0, 0. instant-ngp itself plays a path as a
// uniform cubic B-spline, which passes near, not through, its keys.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <nlohmann/json.hpp>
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

// ---- files ----

enum class CameraPathFormat { kPleno, kNerfstudio, kInstantNgp };

struct NgpSpace {
  double scale = 0.33;
  Eigen::Vector3d offset{0.5, 0.5, 0.5};
};

struct CameraPathIoOptions {
  // nerfstudio: read the editable "keyframes" instead of the dense "camera_path" frames.
  bool nerfstudio_keyframes = false;
  NgpSpace ngp;
  double ngp_seconds_per_key = 1.0;  // instant-ngp keys get times 0, s, 2s, ...
  // Writing nerfstudio files: size and rate for the dense frames when the path has none.
  int default_width = 512, default_height = 512;
  double default_fps = 30;
};

// The format of a parsed document: "format": "pleno-camera-path" -> kPleno; "camera_path" or
// "keyframes" with "render_width"/"matrix" -> kNerfstudio; "path" of {"R", "T"} -> kInstantNgp.
// Throws pleno::Error naming `name` when it is none of them.
CameraPathFormat detect_camera_path_format(const nlohmann::json& doc, const std::string& name);
// By file extension-free content; the format of a save is chosen by the caller.
CameraPath camera_path_from_json(const nlohmann::json& doc, const std::string& name,
                                 const CameraPathIoOptions& options = {});
nlohmann::json camera_path_to_json(const CameraPath& path, CameraPathFormat format,
                                   const CameraPathIoOptions& options = {});
CameraPath load_camera_path(const std::string& file, const CameraPathIoOptions& options = {});
// Written atomically (temporary file + rename).
void save_camera_path(const std::string& file, const CameraPath& path, CameraPathFormat format,
                      const CameraPathIoOptions& options = {});
// "pleno", "nerfstudio" ("ns"), "instant-ngp" ("ngp"); throws pleno::Error otherwise.
CameraPathFormat parse_camera_path_format(const std::string& text);

// ---- generators ----

// Camera-to-world pose at eye looking at target; `up` is the world direction that appears up in
// the image (must not be parallel to the view direction).
Pose look_at_pose(const Eigen::Vector3d& eye, const Eigen::Vector3d& target, const Eigen::Vector3d& up);

struct OrbitOptions {
  Eigen::Vector3d centre{0, 0, 0};
  Eigen::Vector3d up{0, 0, 1};
  double radius = 4.0;           // distance from the centre, world units
  double elevation_deg = 25.0;   // above the plane through the centre normal to up
  double start_azimuth_deg = 0;  // measured from the first horizontal axis towards the second
  int keys = 36;                 // keys on the circle (a loop)
  double duration = 6.0;         // seconds for one revolution
  double fov_y = 0.6911;         // radians
};
// One counter-clockwise (about up) revolution, every key looking at the centre. With as many keys
// as frames, every rendered frame is a key (exactly on the circle).
CameraPath orbit_path(const OrbitOptions& options);

struct SpiralOptions {
  int rotations = 2;
  double z_rate = 0.5;        // oscillations along the view axis per rotation
  double radius_scale = 1.0;  // times the 90th-percentile camera offsets from their mean
  double focus_distance = 0;  // 0: distance from the mean camera to `focus` along its view axis
  Eigen::Vector3d focus{0, 0, 0};
  int keys_per_rotation = 24;
  double duration = 8.0;
  double fov_y = 0.6911;
};
// Forward-facing (LLFF-style) spiral around the average of `cameras` (mean centre, mean axes made
// orthonormal), looking at the focus point on its view axis. A loop. Throws with no cameras.
CameraPath spiral_path(const std::vector<Pose>& cameras, const SpiralOptions& options);

struct TrainPathOptions {
  int max_keys = 0;  // 0: every camera; else every k-th camera of the chain, at most this many
  double duration = 10.0;
  double fov_y = 0.6911;  // used where fov_y per camera is not given
};
// Keys at the cameras, ordered by a greedy nearest-neighbour chain starting at the camera farthest
// from their centroid; key times proportional to the distance travelled. An open path.
CameraPath training_cameras_path(const std::vector<Pose>& cameras, const std::vector<double>& fov_y,
                                 const TrainPathOptions& options);

// The greedy nearest-neighbour order used above (indices into centres).
std::vector<int> nearest_neighbour_chain(const std::vector<Eigen::Vector3d>& centres);

}  // namespace pleno
