#include "core/camera/camera_path.h"

#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <numeric>

#include "core/util/json.h"
#include "core/util/error.h"
#include "core/util/file_util.h"
#include "core/util/log.h"

using json = nlohmann::json;

namespace pleno {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = kPi / 180.0;
constexpr int kPlenoPathVersion = 1;
constexpr const char* kPlenoPathFormat = "pleno-camera-path";

// ---- quaternion helpers ----

// Rotation vector (axis * angle, angle in [0, pi]) of a unit quaternion, taking the short way.
Eigen::Vector3d quat_log(Eigen::Quaterniond q) {
  if (q.w() < 0) q.coeffs() = -q.coeffs();
  const Eigen::Vector3d v = q.vec();
  const double n = v.norm();
  if (n < 1e-12) return 2.0 * v / std::max(q.w(), 1e-300);
  return v * (2.0 * std::atan2(n, q.w()) / n);
}

Eigen::Quaterniond quat_exp(const Eigen::Vector3d& r) {
  const double theta = r.norm();
  if (theta < 1e-12) return Eigen::Quaterniond(1.0, 0.5 * r.x(), 0.5 * r.y(), 0.5 * r.z()).normalized();
  const Eigen::Vector3d v = r * (std::sin(0.5 * theta) / theta);
  return Eigen::Quaterniond(std::cos(0.5 * theta), v.x(), v.y(), v.z());
}

// Shortest-arc slerp (Eigen's slerp flips the sign of `b` when the dot product is negative).
Eigen::Quaterniond slerp(const Eigen::Quaterniond& a, const Eigen::Quaterniond& b, double u) {
  return a.slerp(u, b).normalized();
}

// Nearest rotation to a 3x3 matrix; false when it is far from one (not rigid, or a reflection).
bool nearest_rotation(const Eigen::Matrix3d& m, Eigen::Matrix3d* r) {
  if (!m.allFinite()) return false;
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(m, Eigen::ComputeFullU | Eigen::ComputeFullV);
  *r = svd.matrixU() * svd.matrixV().transpose();
  if (r->determinant() < 0) return false;
  return (m - *r).cwiseAbs().maxCoeff() < 1e-3;
}

// ---- JSON reading with errors naming the file and the field ----

const json& member(const json& obj, const char* key, const std::string& name, const std::string& field) {
  auto it = obj.find(key);
  if (it == obj.end()) throw_error(name, field.empty() ? key : field + "." + key, "missing");
  return *it;
}

std::string sub(const std::string& field, const char* key) {
  return field.empty() ? key : field + "." + key;
}

double finite_number(const json& v, const std::string& name, const std::string& field) {
  if (!v.is_number()) throw_error(name, field, "expected a number, got " + v.dump());
  const double x = v.get<double>();
  if (!std::isfinite(x)) throw_error(name, field, "expected a finite number");
  return x;
}

template <int N>
Eigen::Matrix<double, N, 1> number_array(const json& v, const std::string& name, const std::string& field) {
  if (!v.is_array() || v.size() != size_t(N))
    throw_error(name, field, "expected an array of " + std::to_string(N) + " numbers, got " + v.dump());
  Eigen::Matrix<double, N, 1> out;
  for (int i = 0; i < N; ++i) out[i] = finite_number(v[size_t(i)], name, field + "[" + std::to_string(i) + "]");
  return out;
}

bool bool_value(const json& obj, const char* key, bool fallback, const std::string& name, const std::string& field) {
  auto it = obj.find(key);
  if (it == obj.end() || it->is_null()) return fallback;
  if (it->is_boolean()) return it->get<bool>();
  if (it->is_number()) return it->get<double>() != 0;
  throw_error(name, sub(field, key), "expected true or false, got " + it->dump());
}

int positive_int(const json& v, const std::string& name, const std::string& field) {
  const double x = finite_number(v, name, field);
  if (!(x >= 1 && x <= 65536 && x == std::floor(x)))
    throw_error(name, field, "expected a whole number of pixels in [1, 65536], got " + v.dump());
  return int(x);
}

double fov_from_degrees(const json& v, const std::string& name, const std::string& field) {
  const double deg = finite_number(v, name, field);
  if (!(deg > 0 && deg < 180))
    throw_error(name, field, "expected a field of view in degrees in (0, 180), got " + v.dump());
  return deg * kDeg;
}

Eigen::Quaterniond unit_quaternion(const Eigen::Vector4d& wxyz, const std::string& name, const std::string& field) {
  const double n = wxyz.norm();
  if (!(n > 1e-6)) throw_error(name, field, "expected a non-zero quaternion");
  return Eigen::Quaterniond(wxyz[0] / n, wxyz[1] / n, wxyz[2] / n, wxyz[3] / n);
}

// A 4x4 matrix as 16 numbers row-major (nerfstudio), or as 4 (or 3) rows of 4.
Pose matrix_pose(const json& v, const std::string& name, const std::string& field) {
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  if (v.is_array() && v.size() == 16) {
    for (int i = 0; i < 16; ++i)
      m(i / 4, i % 4) = finite_number(v[size_t(i)], name, field + "[" + std::to_string(i) + "]");
  } else if (v.is_array() && (v.size() == 4 || v.size() == 3)) {
    for (size_t r = 0; r < v.size(); ++r)
      m.row(int(r)) = number_array<4>(v[r], name, field + "[" + std::to_string(r) + "]");
  } else {
    throw_error(name, field, "expected a 4x4 matrix as 16 numbers (row-major) or 4 rows of 4 numbers");
  }
  if ((m.row(3) - Eigen::RowVector4d(0, 0, 0, 1)).cwiseAbs().maxCoeff() > 1e-6)
    throw_error(name, field, "expected the last row to be [0, 0, 0, 1]");
  Eigen::Matrix3d r;
  if (!nearest_rotation(m.topLeftCorner<3, 3>(), &r))
    throw_error(name, field, "expected a rigid camera-to-world matrix (orthonormal rotation, determinant +1)");
  Pose p;
  p.leftCols<3>() = r;
  p.col(3) = m.topRightCorner<3, 1>();
  return p;
}

json pose_to_flat(const Pose& p) {
  json a = json::array();
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) a.push_back(p(r, c));
  for (double x : {0.0, 0.0, 0.0, 1.0}) a.push_back(x);
  return a;
}

// ---- Pleno's own format ----

CameraPath read_pleno(const json& doc, const std::string& name) {
  const json& ver = member(doc, "version", name, "");
  const double version = finite_number(ver, name, "version");
  if (version != std::floor(version) || version < 1)
    throw_error(name, "version", "expected a positive whole number, got " + ver.dump());
  if (version > kPlenoPathVersion)
    throw_error(name, "version",
                strprintf("version %d is newer than this Pleno reads (%d)", int(version), kPlenoPathVersion));
  CameraPath path;
  path.loop = bool_value(doc, "loop", false, name, "");
  path.constant_speed = bool_value(doc, "constant_speed", false, name, "");
  if (path.loop) path.loop_duration = finite_number(member(doc, "duration", name, ""), name, "duration");
  if (auto it = doc.find("render"); it != doc.end()) {
    if (!it->is_object()) throw_error(name, "render", "expected an object with width, height, fps");
    if (it->contains("width")) path.width = positive_int((*it)["width"], name, "render.width");
    if (it->contains("height")) path.height = positive_int((*it)["height"], name, "render.height");
    if (it->contains("fps")) {
      path.fps = finite_number((*it)["fps"], name, "render.fps");
      if (!(path.fps > 0)) throw_error(name, "render.fps", "expected a positive frame rate");
    }
  }
  const json& keys = member(doc, "keyframes", name, "");
  if (!keys.is_array()) throw_error(name, "keyframes", "expected an array of keyframes");
  for (size_t i = 0; i < keys.size(); ++i) {
    const std::string f = "keyframes[" + std::to_string(i) + "]";
    const json& k = keys[i];
    if (!k.is_object()) throw_error(name, f, "expected an object with time, position, rotation_wxyz, fov_y_deg");
    CameraKey key;
    key.time = finite_number(member(k, "time", name, f), name, f + ".time");
    key.position = number_array<3>(member(k, "position", name, f), name, f + ".position");
    key.rotation = unit_quaternion(number_array<4>(member(k, "rotation_wxyz", name, f), name, f + ".rotation_wxyz"),
                                   name, f + ".rotation_wxyz");
    key.fov_y = fov_from_degrees(member(k, "fov_y_deg", name, f), name, f + ".fov_y_deg");
    path.keys.push_back(key);
  }
  return path;
}

json write_pleno(const CameraPath& path) {
  json doc = {{"format", kPlenoPathFormat},
              {"version", kPlenoPathVersion},
              {"loop", path.loop},
              {"constant_speed", path.constant_speed}};
  if (path.loop) doc["duration"] = path.loop_duration;
  json render = json::object();
  if (path.width > 0) render["width"] = path.width;
  if (path.height > 0) render["height"] = path.height;
  if (path.fps > 0) render["fps"] = path.fps;
  if (!render.empty()) doc["render"] = render;
  json keys = json::array();
  for (const CameraKey& k : path.keys) {
    const Eigen::Quaterniond q = k.rotation.normalized();
    keys.push_back({{"time", k.time},
                    {"position", {k.position.x(), k.position.y(), k.position.z()}},
                    {"rotation_wxyz", {q.w(), q.x(), q.y(), q.z()}},
                    {"fov_y_deg", k.fov_y / kDeg}});
  }
  doc["keyframes"] = keys;
  return doc;
}

// ---- nerfstudio ----

CameraPath read_nerfstudio(const json& doc, const std::string& name, const CameraPathIoOptions& opts) {
  CameraPath path;
  if (doc.contains("render_width")) path.width = positive_int(doc["render_width"], name, "render_width");
  if (doc.contains("render_height")) path.height = positive_int(doc["render_height"], name, "render_height");
  if (doc.contains("fps")) {
    path.fps = finite_number(doc["fps"], name, "fps");
    if (!(path.fps > 0)) throw_error(name, "fps", "expected a positive frame rate");
  }
  auto dense = doc.find("camera_path");
  auto keyframes = doc.find("keyframes");
  const bool has_dense = dense != doc.end() && dense->is_array() && !dense->empty();
  const bool has_keys = keyframes != doc.end() && keyframes->is_array() && !keyframes->empty();
  const bool use_keys = has_keys && (opts.nerfstudio_keyframes || !has_dense);
  if (!use_keys) {
    if (dense == doc.end()) throw_error(name, "camera_path", "missing; expected the list of frames (or \"keyframes\")");
    if (!dense->is_array() || dense->empty())
      throw_error(name, "camera_path", "expected a non-empty array of {camera_to_world, fov}");
    double fps = path.fps;
    if (!(fps > 0) && doc.contains("seconds")) {
      const double seconds = finite_number(doc["seconds"], name, "seconds");
      if (seconds > 0) fps = double(dense->size()) / seconds;
    }
    if (!(fps > 0)) fps = opts.default_fps;
    path.fps = fps;
    for (size_t i = 0; i < dense->size(); ++i) {
      const std::string f = "camera_path[" + std::to_string(i) + "]";
      const json& c = (*dense)[i];
      if (!c.is_object()) throw_error(name, f, "expected an object with camera_to_world and fov");
      const Pose p = matrix_pose(member(c, "camera_to_world", name, f), name, f + ".camera_to_world");
      const double fov = fov_from_degrees(member(c, "fov", name, f), name, f + ".fov");
      path.keys.push_back(CameraKey::from_pose(p, fov, double(i) / fps));
    }
    return path;
  }
  double default_transition = 0.5;
  if (doc.contains("default_transition_sec")) {
    default_transition = finite_number(doc["default_transition_sec"], name, "default_transition_sec");
    if (!(default_transition > 0)) throw_error(name, "default_transition_sec", "expected a positive number of seconds");
  }
  path.loop = bool_value(doc, "is_cycle", false, name, "");
  std::vector<double> transition(keyframes->size(), default_transition);
  for (size_t i = 0; i < keyframes->size(); ++i) {
    const std::string f = "keyframes[" + std::to_string(i) + "]";
    const json& k = (*keyframes)[i];
    if (!k.is_object()) throw_error(name, f, "expected an object with matrix and fov");
    const Pose p = matrix_pose(member(k, "matrix", name, f), name, f + ".matrix");
    double fov = 0.0;
    if (k.contains("fov")) {
      fov = fov_from_degrees(k["fov"], name, f + ".fov");
    } else {
      fov = fov_from_degrees(member(doc, "default_fov", name, ""), name, "default_fov");
    }
    if (bool_value(k, "override_transition_enabled", false, name, f)) {
      auto it = k.find("override_transition_sec");
      if (it != k.end() && !it->is_null()) {
        transition[i] = finite_number(*it, name, f + ".override_transition_sec");
        if (!(transition[i] > 0))
          throw_error(name, f + ".override_transition_sec", "expected a positive number of seconds");
      }
    }
    path.keys.push_back(CameraKey::from_pose(p, fov, 0.0));
  }
  // Key i's transition is the time from key i - 1; key 0's closes the cycle.
  for (size_t i = 1; i < path.keys.size(); ++i) path.keys[i].time = path.keys[i - 1].time + transition[i];
  if (path.loop) path.loop_duration = path.keys.back().time + transition[0];
  return path;
}

json write_nerfstudio(const CameraPath& path, const CameraPathIoOptions& opts) {
  const int w = path.width > 0 ? path.width : opts.default_width;
  const int h = path.height > 0 ? path.height : opts.default_height;
  const double fps = path.fps > 0 ? path.fps : opts.default_fps;
  const double aspect = double(w) / h;
  const PathSpline spline(path);
  const size_t n = path.keys.size();
  double mean_transition = 2.0;
  if (n >= 2) mean_transition = (path.keys.back().time - path.keys.front().time) / double(n - 1);
  if (path.loop) mean_transition = path.loop_duration / double(n);
  json keys = json::array();
  for (size_t i = 0; i < n; ++i) {
    const CameraKey& k = path.keys[i];
    json e = {{"matrix", pose_to_flat(k.pose())}, {"fov", k.fov_y / kDeg}, {"aspect", aspect}};
    if (i > 0) {
      e["override_transition_enabled"] = true;
      e["override_transition_sec"] = k.time - path.keys[i - 1].time;
    } else if (path.loop) {
      e["override_transition_enabled"] = true;
      e["override_transition_sec"] = path.loop_duration - (path.keys.back().time - path.keys.front().time);
    } else {
      e["override_transition_enabled"] = false;
      e["override_transition_sec"] = nullptr;
    }
    keys.push_back(e);
  }
  const int frames = path_frame_count(path, fps);
  json dense = json::array();
  for (int i = 0; i < frames; ++i) {
    const CameraSample s = spline.at(path_frame_time(path, i, frames));
    dense.push_back({{"camera_to_world", pose_to_flat(s.c2w)}, {"fov", s.fov_y / kDeg}, {"aspect", aspect}});
  }
  return {{"camera_type", "perspective"},
          {"render_width", w},
          {"render_height", h},
          {"fps", fps},
          {"seconds", frames / fps},
          {"is_cycle", path.loop},
          {"smoothness_value", 0.0},
          {"default_fov", n ? path.keys[0].fov_y / kDeg : 50.0},
          {"default_transition_sec", mean_transition},
          {"keyframes", keys},
          {"camera_path", dense}};
}

// ---- instant-ngp ----

// P (x, y, z) = (y, z, x): instant-ngp's cycle of the world axes.
Eigen::Matrix3d ngp_axes() {
  Eigen::Matrix3d p;
  p << 0, 1, 0, 0, 0, 1, 1, 0, 0;
  return p;
}

CameraPath read_ngp(const json& doc, const std::string& name, const CameraPathIoOptions& opts) {
  const json& arr = member(doc, "path", name, "");
  if (!arr.is_array()) throw_error(name, "path", "expected an array of keyframes {R, T, fov}");
  if (!(opts.ngp.scale > 0)) throw_error(name, "scale", "the ngp space scale must be positive");
  CameraPath path;
  path.loop = bool_value(doc, "loop", false, name, "");
  const Eigen::Matrix3d P = ngp_axes();
  for (size_t i = 0; i < arr.size(); ++i) {
    const std::string f = "path[" + std::to_string(i) + "]";
    const json& k = arr[i];
    if (!k.is_object()) throw_error(name, f, "expected an object with R, T and fov");
    const Eigen::Vector4d xyzw = number_array<4>(member(k, "R", name, f), name, f + ".R");
    const Eigen::Quaterniond q_ngp =
        unit_quaternion(Eigen::Vector4d(xyzw[3], xyzw[0], xyzw[1], xyzw[2]), name, f + ".R");
    const Eigen::Vector3d t_ngp = number_array<3>(member(k, "T", name, f), name, f + ".T");
    const double fov = fov_from_degrees(member(k, "fov", name, f), name, f + ".fov");
    Pose c2w;
    c2w.leftCols<3>() = P.transpose() * q_ngp.toRotationMatrix();
    c2w.col(1) = -c2w.col(1);
    c2w.col(2) = -c2w.col(2);
    c2w.col(3) = (P.transpose() * t_ngp - opts.ngp.offset) / opts.ngp.scale;
    path.keys.push_back(CameraKey::from_pose(c2w, fov, double(i) * opts.ngp_seconds_per_key));
  }
  if (path.loop) path.loop_duration = double(path.keys.size()) * opts.ngp_seconds_per_key;
  return path;
}

json write_ngp(const CameraPath& path, const CameraPathIoOptions& opts) {
  const Eigen::Matrix3d P = ngp_axes();
  json arr = json::array();
  for (const CameraKey& k : path.keys) {
    Eigen::Matrix3d r = k.rotation.normalized().toRotationMatrix();
    r.col(1) = -r.col(1);
    r.col(2) = -r.col(2);
    const Eigen::Quaterniond q(P * r);
    const Eigen::Vector3d t = P * (opts.ngp.scale * k.position + opts.ngp.offset);
    arr.push_back({{"R", {q.x(), q.y(), q.z(), q.w()}},
                   {"T", {t.x(), t.y(), t.z()}},
                   {"fov", k.fov_y / kDeg},
                   {"scale", 1.0},
                   {"slice", 0.0},
                   {"aperture_size", 0.0}});
  }
  json doc = {{"path", arr}, {"time", 0.0}};
  if (path.loop) doc["loop"] = true;
  return doc;
}

// ---- spline helpers ----

// Weighted three-point derivative at a key from the slopes before (over h_prev) and after.
template <class T>
T three_point(const T& d_prev, const T& d_next, double h_prev, double h_next) {
  return (h_next * d_prev + h_prev * d_next) / (h_prev + h_next);
}

// The tangent at a key shortened to at most three times the slower of its two chord velocities
// (the Fritsch-Carlson bound): a short segment next to a long one then does not overshoot or
// loop. Both segments share the limited tangent, so the curve stays C1.
Eigen::Vector3d limit_tangent(const Eigen::Vector3d& m, const Eigen::Vector3d& d_prev, const Eigen::Vector3d& d_next) {
  const double cap = 3.0 * std::min(d_prev.norm(), d_next.norm()), len = m.norm();
  return len > cap ? Eigen::Vector3d(m * (cap / len)) : m;
}

// 5-point Gauss-Legendre nodes and weights on [-1, 1].
constexpr double kGaussX[5] = {0.0, -0.5384693101056831, 0.5384693101056831, -0.9061798459386640, 0.9061798459386640};
constexpr double kGaussW[5] = {0.5688888888888889, 0.4786286704993665, 0.4786286704993665, 0.2369268850561891,
                               0.2369268850561891};
constexpr int kArcSubdivisions = 16;  // quadrature intervals per segment

}  // namespace

// ---- keys and paths ----

Pose CameraKey::pose() const {
  Pose p;
  p.leftCols<3>() = rotation.normalized().toRotationMatrix();
  p.col(3) = position;
  return p;
}

CameraKey CameraKey::from_pose(const Pose& c2w, double fov_y_in, double time_in) {
  CameraKey k;
  k.position = c2w.col(3);
  Eigen::Matrix3d r = c2w.leftCols<3>();
  Eigen::Matrix3d rn;
  if (nearest_rotation(r, &rn)) r = rn;
  k.rotation = Eigen::Quaterniond(r).normalized();
  k.fov_y = fov_y_in;
  k.time = time_in;
  return k;
}

double CameraPath::duration() const {
  if (keys.empty()) return 0.0;
  if (loop) return loop_duration;
  return keys.back().time - keys.front().time;
}

Intrinsics CameraSample::intrinsics(int width, int height) const {
  Intrinsics k;
  k.width = width;
  k.height = height;
  k.fy = focal_from_fov(fov_y, height);
  k.fx = k.fy;
  k.cx = 0.5 * width;
  k.cy = 0.5 * height;
  return k;
}

void validate_camera_path(const CameraPath& path, const std::string& name) {
  if (path.keys.empty()) throw_error(name, "keyframes", "expected at least one keyframe");
  for (size_t i = 0; i < path.keys.size(); ++i) {
    const CameraKey& k = path.keys[i];
    const std::string f = "keyframes[" + std::to_string(i) + "]";
    if (!std::isfinite(k.time)) throw_error(name, f + ".time", "expected a finite time");
    if (!k.position.allFinite()) throw_error(name, f + ".position", "expected finite coordinates");
    if (!k.rotation.coeffs().allFinite() || !(k.rotation.norm() > 1e-6))
      throw_error(name, f + ".rotation", "expected a finite, non-zero quaternion");
    if (!(k.fov_y > 0 && k.fov_y < kPi)) throw_error(name, f + ".fov", "expected a field of view in (0, 180) degrees");
    if (i > 0 && !(k.time > path.keys[i - 1].time))
      throw_error(name, f + ".time",
                  strprintf("expected times to increase: %g does not follow %g", k.time, path.keys[i - 1].time));
  }
  if (path.loop && path.keys.size() > 1) {
    const double span = path.keys.back().time - path.keys.front().time;
    if (!(std::isfinite(path.loop_duration) && path.loop_duration > span))
      throw_error(
          name, "duration",
          strprintf("a loop needs a duration longer than its keys' span (%g s), got %g", span, path.loop_duration));
  }
}

PathSpline::PathSpline(const CameraPath& path) {
  validate_camera_path(path);
  const std::vector<CameraKey>& k = path.keys;
  const int n = int(k.size());
  m_loop = path.loop && n > 1;
  m_constant_speed = path.constant_speed;
  m_t0 = k.front().time;
  m_duration = n > 1 ? path.duration() : 0.0;
  m_single = k.front();
  m_single.rotation.normalize();
  if (n == 1) return;

  // Unwrapped key index i (may be -1 or n for a loop) -> key and time.
  auto key = [&](int i) -> const CameraKey& { return k[size_t(((i % n) + n) % n)]; };
  auto time = [&](int i) {
    const int wraps = i < 0 ? -1 : i / n;
    return key(i).time + wraps * m_duration;
  };
  const int n_seg = m_loop ? n : n - 1;
  // Slopes and relative rotations of the segments (index s runs from key s to key s + 1).
  auto seg_h = [&](int s) { return time(s + 1) - time(s); };
  auto seg_d = [&](int s) { return Eigen::Vector3d((key(s + 1).position - key(s).position) / seg_h(s)); };
  auto seg_f = [&](int s) { return (key(s + 1).fov_y - key(s).fov_y) / seg_h(s); };
  auto seg_r = [&](int s) {
    return Eigen::Vector3d(quat_log(key(s).rotation.normalized().conjugate() * key(s + 1).rotation.normalized()) /
                           seg_h(s));
  };
  std::vector<Eigen::Vector3d> m(static_cast<size_t>(n)), w(static_cast<size_t>(n));
  std::vector<double> g(static_cast<size_t>(n));
  for (int i = 0; i < n; ++i) {
    const bool has_prev = m_loop || i > 0, has_next = m_loop || i < n - 1;
    if (has_prev && has_next) {
      const double hp = seg_h(i - 1), hn = seg_h(i);
      m[size_t(i)] = limit_tangent(three_point(seg_d(i - 1), seg_d(i), hp, hn), seg_d(i - 1), seg_d(i));
      w[size_t(i)] = limit_tangent(three_point(seg_r(i - 1), seg_r(i), hp, hn), seg_r(i - 1), seg_r(i));
      const double fp = seg_f(i - 1), fn = seg_f(i);
      // Scalar: also flat at a local extremum, so the field of view never overshoots its keys.
      g[size_t(i)] = fp * fn <= 0 ? 0.0
                                  : std::clamp(three_point(fp, fn, hp, hn), -3 * std::min(std::abs(fp), std::abs(fn)),
                                               3 * std::min(std::abs(fp), std::abs(fn)));
    } else if (has_next) {
      m[size_t(i)] = seg_d(i);
      g[size_t(i)] = seg_f(i);
      w[size_t(i)] = seg_r(i);
    } else {
      m[size_t(i)] = seg_d(i - 1);
      g[size_t(i)] = seg_f(i - 1);
      w[size_t(i)] = seg_r(i - 1);
    }
  }
  auto wrap = [&](int i) { return size_t(((i % n) + n) % n); };
  for (int s = 0; s < n_seg; ++s) {
    Segment seg;
    seg.t0 = time(s);
    seg.h = seg_h(s);
    seg.p0 = key(s).position;
    seg.p1 = key(s + 1).position;
    seg.m0 = m[wrap(s)];
    seg.m1 = m[wrap(s + 1)];
    seg.f0 = key(s).fov_y;
    seg.f1 = key(s + 1).fov_y;
    seg.g0 = g[wrap(s)];
    seg.g1 = g[wrap(s + 1)];
    seg.q0 = key(s).rotation.normalized();
    seg.q1 = key(s + 1).rotation.normalized();
    if (seg.q0.dot(seg.q1) < 0) seg.q1.coeffs() = -seg.q1.coeffs();
    seg.a = (seg.q0 * quat_exp(w[wrap(s)] * (seg.h / 3.0))).normalized();
    seg.b = (seg.q1 * quat_exp(-w[wrap(s + 1)] * (seg.h / 3.0))).normalized();
    m_segments.push_back(seg);
  }

  // Arc length table.
  m_arc_t.push_back(m_t0);
  m_arc_s.push_back(0.0);
  for (int s = 0; s < n_seg; ++s) {
    const Segment& seg = m_segments[size_t(s)];
    for (int j = 0; j < kArcSubdivisions; ++j) {
      const double ta = seg.t0 + seg.h * j / kArcSubdivisions, tb = seg.t0 + seg.h * (j + 1) / kArcSubdivisions;
      m_arc_s.push_back(m_arc_s.back() + arc_between(seg, ta, tb));
      m_arc_t.push_back(tb);
      m_arc_segment.push_back(s);
    }
  }
  m_length = m_arc_s.back();
}

int PathSpline::segment_of(double t) const {
  // Last segment starting at or before t.
  auto it =
      std::upper_bound(m_segments.begin(), m_segments.end(), t, [](double v, const Segment& s) { return v < s.t0; });
  const int i = int(it - m_segments.begin()) - 1;
  return std::clamp(i, 0, int(m_segments.size()) - 1);
}

Eigen::Vector3d PathSpline::velocity(const Segment& s, double t) const {
  const double u = (t - s.t0) / s.h;
  const double d00 = 6 * u * u - 6 * u, d10 = 3 * u * u - 4 * u + 1, d01 = -d00, d11 = 3 * u * u - 2 * u;
  return (d00 * s.p0 + d01 * s.p1) / s.h + d10 * s.m0 + d11 * s.m1;
}

double PathSpline::arc_between(const Segment& s, double ta, double tb) const {
  const double half = 0.5 * (tb - ta), mid = 0.5 * (ta + tb);
  double sum = 0;
  for (int i = 0; i < 5; ++i) sum += kGaussW[i] * velocity(s, mid + half * kGaussX[i]).norm();
  return sum * half;
}

double PathSpline::remap(double t) const {
  if (!m_constant_speed || m_segments.empty() || !(m_length > 1e-12) || !(m_duration > 0)) return t;
  double tau = t - m_t0;
  if (m_loop) {
    tau = std::fmod(tau, m_duration);
    if (tau < 0) tau += m_duration;
  } else {
    tau = std::clamp(tau, 0.0, m_duration);
  }
  const double target = tau / m_duration * m_length;
  // Quadrature interval holding the target length.
  auto it = std::upper_bound(m_arc_s.begin(), m_arc_s.end(), target);
  int j = std::clamp(int(it - m_arc_s.begin()) - 1, 0, int(m_arc_segment.size()) - 1);
  const Segment& seg = m_segments[size_t(m_arc_segment[size_t(j)])];
  double lo = m_arc_t[size_t(j)], hi = m_arc_t[size_t(j) + 1];
  const double s_lo = m_arc_s[size_t(j)], s_hi = m_arc_s[size_t(j) + 1];
  if (!(s_hi > s_lo)) return lo;
  double x = lo + (hi - lo) * std::clamp((target - s_lo) / (s_hi - s_lo), 0.0, 1.0);
  // Safeguarded Newton on F(x) = s_lo + arc(lo, x) - target, increasing in x.
  for (int iter = 0; iter < 40; ++iter) {
    const double f = s_lo + arc_between(seg, m_arc_t[size_t(j)], x) - target;
    if (std::abs(f) <= 1e-13 * m_length) break;
    if (f > 0)
      hi = x;
    else
      lo = x;
    const double v = velocity(seg, x).norm();
    double next = v > 0 ? x - f / v : 0.5 * (lo + hi);
    if (!(next > lo && next < hi)) next = 0.5 * (lo + hi);
    x = next;
    if (hi - lo < 1e-15 * std::max(1.0, std::abs(hi))) break;
  }
  return x;
}

CameraSample PathSpline::at(double t) const {
  return at_key_time(remap(t));
}

CameraSample PathSpline::at_key_time(double t) const {
  CameraSample out;
  if (m_segments.empty()) {
    out.c2w = m_single.pose();
    out.fov_y = m_single.fov_y;
    return out;
  }
  if (m_loop) {
    double tau = std::fmod(t - m_t0, m_duration);
    if (tau < 0) tau += m_duration;
    t = m_t0 + tau;
  } else {
    t = std::clamp(t, m_t0, m_t0 + m_duration);
  }
  const Segment& s = m_segments[size_t(segment_of(t))];
  const double u = std::clamp((t - s.t0) / s.h, 0.0, 1.0);
  const double u2 = u * u, u3 = u2 * u;
  const double h00 = 2 * u3 - 3 * u2 + 1, h10 = u3 - 2 * u2 + u, h01 = -2 * u3 + 3 * u2, h11 = u3 - u2;
  const Eigen::Vector3d p = h00 * s.p0 + h10 * s.h * s.m0 + h01 * s.p1 + h11 * s.h * s.m1;
  const double fov = h00 * s.f0 + h10 * s.h * s.g0 + h01 * s.f1 + h11 * s.h * s.g1;
  // Spherical de Casteljau.
  const Eigen::Quaterniond b01 = slerp(s.q0, s.a, u), b12 = slerp(s.a, s.b, u), b23 = slerp(s.b, s.q1, u);
  const Eigen::Quaterniond c0 = slerp(b01, b12, u), c1 = slerp(b12, b23, u);
  const Eigen::Quaterniond q = slerp(c0, c1, u);
  out.c2w.leftCols<3>() = q.toRotationMatrix();
  out.c2w.col(3) = p;
  out.fov_y = std::clamp(fov, 1e-3, kPi - 1e-3);
  return out;
}

int path_frame_count(const CameraPath& path, double fps) {
  const double d = path.duration();
  if (path.keys.size() < 2 || !(d > 0) || !(fps > 0)) return 1;
  const long n = std::lround(d * fps);
  return int(std::clamp<long>(path.loop ? n : n + 1, 1, 10'000'000));
}

double path_frame_time(const CameraPath& path, int index, int count) {
  const double d = path.duration(), t0 = path.start_time();
  if (count <= 1) return t0;
  return path.loop ? t0 + d * index / count : t0 + d * index / (count - 1);
}

// ---- files ----

CameraPathFormat detect_camera_path_format(const json& doc, const std::string& name) {
  if (!doc.is_object()) throw_error(name, "", "expected a JSON object at the top level");
  if (auto it = doc.find("format"); it != doc.end()) {
    if (it->is_string() && it->get<std::string>() == kPlenoPathFormat) return CameraPathFormat::kPleno;
    throw_error(name, "format", std::string("expected \"") + kPlenoPathFormat + "\", got " + it->dump());
  }
  if (doc.contains("camera_path") || doc.contains("render_width") || doc.contains("render_height"))
    return CameraPathFormat::kNerfstudio;
  if (auto it = doc.find("keyframes");
      it != doc.end() && it->is_array() && !it->empty() && (*it)[0].is_object() && (*it)[0].contains("matrix"))
    return CameraPathFormat::kNerfstudio;
  if (doc.contains("path")) return CameraPathFormat::kInstantNgp;
  throw_error(name, "",
              "not a camera path: expected Pleno's {\"format\": \"pleno-camera-path\", \"keyframes\": ...}, "
              "nerfstudio's {\"camera_path\": ...} or instant-ngp's {\"path\": [{\"R\", \"T\", \"fov\"}]}");
}

CameraPath camera_path_from_json(const json& doc, const std::string& name, const CameraPathIoOptions& options) {
  CameraPath path;
  switch (detect_camera_path_format(doc, name)) {
    case CameraPathFormat::kPleno:
      path = read_pleno(doc, name);
      break;
    case CameraPathFormat::kNerfstudio:
      path = read_nerfstudio(doc, name, options);
      break;
    case CameraPathFormat::kInstantNgp:
      path = read_ngp(doc, name, options);
      break;
  }
  validate_camera_path(path, name);
  return path;
}

json camera_path_to_json(const CameraPath& path, CameraPathFormat format, const CameraPathIoOptions& options) {
  validate_camera_path(path);
  switch (format) {
    case CameraPathFormat::kPleno:
      return write_pleno(path);
    case CameraPathFormat::kNerfstudio:
      return write_nerfstudio(path, options);
    case CameraPathFormat::kInstantNgp:
      return write_ngp(path, options);
  }
  return {};
}

CameraPath load_camera_path(const std::string& file, const CameraPathIoOptions& options) {
  const JsonFile f = read_json(file);
  return camera_path_from_json(f.doc, file, options);
}

void save_camera_path(const std::string& file, const CameraPath& path, CameraPathFormat format,
                      const CameraPathIoOptions& options) {
  const std::string text = camera_path_to_json(path, format, options).dump(2) + "\n";
  ensure_parent_dir(file);
  write_file_atomic(file, text);
}

CameraPathFormat parse_camera_path_format(const std::string& text) {
  if (text == "pleno") return CameraPathFormat::kPleno;
  if (text == "nerfstudio" || text == "ns") return CameraPathFormat::kNerfstudio;
  if (text == "instant-ngp" || text == "ngp") return CameraPathFormat::kInstantNgp;
  throw Error("unknown camera path format \"" + text + "\": expected pleno, nerfstudio or instant-ngp");
}

// ---- generators ----

Pose look_at_pose(const Eigen::Vector3d& eye, const Eigen::Vector3d& target, const Eigen::Vector3d& up) {
  const Eigen::Vector3d z = (eye - target).normalized();  // the camera looks down -z
  Eigen::Vector3d x = up.cross(z);
  if (x.norm() < 1e-9) x = z.unitOrthogonal().cross(z);  // up parallel to the view: any horizon
  x.normalize();
  const Eigen::Vector3d y = z.cross(x);
  Pose p;
  p.col(0) = x;
  p.col(1) = y;
  p.col(2) = z;
  p.col(3) = eye;
  return p;
}

CameraPath orbit_path(const OrbitOptions& o) {
  if (!(o.radius > 0) || o.keys < 2 || !(o.duration > 0) || !(o.up.norm() > 0))
    throw Error("orbit: expected radius > 0, at least 2 keys, duration > 0 and a non-zero up vector");
  const Eigen::Vector3d up = o.up.normalized();
  // Horizontal axes: e1 along world x projected (or y when up is x), e2 = up x e1.
  Eigen::Vector3d e1 = Eigen::Vector3d::UnitX() - up * up.x();
  if (e1.norm() < 1e-6) e1 = Eigen::Vector3d::UnitY() - up * up.y();
  e1.normalize();
  const Eigen::Vector3d e2 = up.cross(e1);
  const double el = o.elevation_deg * kDeg;
  CameraPath path;
  path.loop = true;
  path.loop_duration = o.duration;
  for (int i = 0; i < o.keys; ++i) {
    const double az = o.start_azimuth_deg * kDeg + 2.0 * kPi * i / o.keys;
    const Eigen::Vector3d eye =
        o.centre + o.radius * (std::cos(el) * (std::cos(az) * e1 + std::sin(az) * e2) + std::sin(el) * up);
    path.keys.push_back(CameraKey::from_pose(look_at_pose(eye, o.centre, up), o.fov_y, o.duration * i / o.keys));
  }
  return path;
}

CameraPath spiral_path(const std::vector<Pose>& cameras, const SpiralOptions& o) {
  if (cameras.empty()) throw Error("spiral: expected at least one camera to spiral around");
  if (o.rotations < 1 || o.keys_per_rotation < 2 || !(o.duration > 0))
    throw Error("spiral: expected at least one rotation, 2 keys per rotation and duration > 0");
  // Average camera: mean centre, mean axes made orthonormal.
  Eigen::Vector3d centre = Eigen::Vector3d::Zero(), back = Eigen::Vector3d::Zero(), up = Eigen::Vector3d::Zero();
  for (const Pose& p : cameras) {
    centre += p.col(3);
    back += p.col(2);
    up += p.col(1);
  }
  centre /= double(cameras.size());
  back.normalize();
  Eigen::Vector3d right = up.cross(back).normalized();
  up = back.cross(right);
  Eigen::Matrix3d axes;
  axes << right, up, back;
  // Radii: 90th percentile of the offsets along each axis (at least a small fraction of the focus
  // distance, so a single camera still spirals).
  double focus = o.focus_distance;
  if (!(focus > 0)) focus = std::max(1e-3, (centre - o.focus).dot(back));
  Eigen::Vector3d radii;
  for (int a = 0; a < 3; ++a) {
    std::vector<double> off;
    for (const Pose& p : cameras) off.push_back(std::abs((p.col(3) - centre).dot(axes.col(a))));
    std::sort(off.begin(), off.end());
    radii[a] = std::max(off[size_t(0.9 * double(off.size() - 1) + 0.5)], 0.05 * focus) * o.radius_scale;
  }
  const Eigen::Vector3d target = centre - focus * back;
  CameraPath path;
  path.loop = true;
  path.loop_duration = o.duration;
  const int n = o.rotations * o.keys_per_rotation;
  for (int i = 0; i < n; ++i) {
    const double theta = 2.0 * kPi * o.rotations * i / n;
    const Eigen::Vector3d local(std::cos(theta) * radii.x(), -std::sin(theta) * radii.y(),
                                -std::sin(theta * o.z_rate) * radii.z());
    const Eigen::Vector3d eye = centre + axes * local;
    path.keys.push_back(CameraKey::from_pose(look_at_pose(eye, target, up), o.fov_y, o.duration * i / n));
  }
  return path;
}

std::vector<int> nearest_neighbour_chain(const std::vector<Eigen::Vector3d>& c) {
  const int n = int(c.size());
  std::vector<int> order;
  if (n == 0) return order;
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& p : c) mean += p;
  mean /= n;
  int cur = 0;
  for (int i = 1; i < n; ++i)
    if ((c[size_t(i)] - mean).squaredNorm() > (c[size_t(cur)] - mean).squaredNorm()) cur = i;
  std::vector<bool> used(size_t(n), false);
  for (int step = 0; step < n; ++step) {
    order.push_back(cur);
    used[size_t(cur)] = true;
    int best = -1;
    for (int j = 0; j < n; ++j)
      if (!used[size_t(j)] && (best < 0 || (c[size_t(j)] - c[size_t(cur)]).squaredNorm() <
                                               (c[size_t(best)] - c[size_t(cur)]).squaredNorm()))
        best = j;
    if (best < 0) break;
    cur = best;
  }
  return order;
}

CameraPath training_cameras_path(const std::vector<Pose>& cameras, const std::vector<double>& fov_y,
                                 const TrainPathOptions& o) {
  if (cameras.empty()) throw Error("training-camera path: the dataset has no training cameras");
  if (!(o.duration > 0)) throw Error("training-camera path: expected duration > 0");
  std::vector<Eigen::Vector3d> centres;
  for (const Pose& p : cameras) centres.push_back(p.col(3));
  std::vector<int> order = nearest_neighbour_chain(centres);
  if (o.max_keys > 0 && int(order.size()) > o.max_keys) {
    const int stride = (int(order.size()) + o.max_keys - 1) / o.max_keys;
    std::vector<int> kept;
    for (size_t i = 0; i < order.size(); i += size_t(stride)) kept.push_back(order[i]);
    order = kept;
  }
  // Times proportional to the distance travelled (equal steps if every camera sits in one place).
  std::vector<double> dist(order.size(), 0.0);
  for (size_t i = 1; i < order.size(); ++i)
    dist[i] = dist[i - 1] + (centres[size_t(order[i])] - centres[size_t(order[i - 1])]).norm();
  const double total = dist.back();
  CameraPath path;
  for (size_t i = 0; i < order.size(); ++i) {
    const int c = order[i];
    const double fov = size_t(c) < fov_y.size() ? fov_y[size_t(c)] : o.fov_y;
    double t = order.size() > 1 ? o.duration * double(i) / double(order.size() - 1) : 0.0;
    if (total > 1e-12) t = o.duration * dist[i] / total;
    if (i > 0 && !(t > path.keys.back().time)) continue;  // two cameras at one place: keep the first
    path.keys.push_back(CameraKey::from_pose(cameras[size_t(c)], fov, t));
  }
  return path;
}

}  // namespace pleno
