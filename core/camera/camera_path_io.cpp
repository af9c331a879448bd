#include "core/camera/camera_path_io.h"

#include <algorithm>
#include <cmath>

#include "core/camera/pose_json.h"
#include "core/util/error.h"
#include "core/util/file_util.h"
#include "core/util/json.h"
#include "core/util/log.h"

using json = nlohmann::json;

namespace pleno {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = kPi / 180.0;
constexpr int kPlenoPathVersion = 1;
constexpr const char* kPlenoPathFormat = "pleno-camera-path";

// ---- values with errors naming the file and the field (core/util/json.h) ----

// Absent or null: the fallback; else true/false or 0/1 (as other tools write it).
bool flag_or(const JsonField& obj, const char* key, bool fallback) {
  const auto v = obj.find(key);
  return v ? v->flag() : fallback;
}

Eigen::Vector3d vector3(const JsonField& v) {
  const std::vector<double> x = v.numbers(3);
  return {x[0], x[1], x[2]};
}

int pixels(const JsonField& v) {
  const double x = v.number();
  if (!(x >= 1 && x <= 65536 && x == std::floor(x)))
    v.fail("expected a whole number of pixels in [1, 65536], got " + v.value().dump());
  return int(x);
}

double positive(const JsonField& v, const char* what) {
  const double x = v.number();
  if (!(x > 0)) v.fail(std::string("expected a positive ") + what);
  return x;
}

double fov_from_degrees(const JsonField& v) {
  const double deg = v.number();
  if (!(deg > 0 && deg < 180)) v.fail("expected a field of view in degrees in (0, 180), got " + v.value().dump());
  return deg * kDeg;
}

Eigen::Quaterniond unit_quaternion(const JsonField& v, const Eigen::Vector4d& wxyz) {
  const double n = wxyz.norm();
  if (!(n > 1e-6)) v.fail("expected a non-zero quaternion");
  return Eigen::Quaterniond(wxyz[0] / n, wxyz[1] / n, wxyz[2] / n, wxyz[3] / n);
}

// nerfstudio's matrices: 16 numbers row-major, or 4 (or 3) rows of 4.
Pose matrix_pose(const JsonField& v) { return parse_pose_matrix(v, {.flat = true, .three_rows = true}); }

// ---- Pleno's own format ----

CameraPath read_pleno(const json& json_doc, const std::string& name) {
  const JsonField doc(json_doc, name);
  const JsonField ver = doc.member("version");
  const double version = ver.number();
  if (version != std::floor(version) || version < 1) ver.fail("expected a positive whole number, got " + ver.value().dump());
  if (version > kPlenoPathVersion)
    ver.fail(strprintf("version %d is newer than this Pleno reads (%d)", int(version), kPlenoPathVersion));
  CameraPath path;
  path.loop = flag_or(doc, "loop", false);
  path.constant_speed = flag_or(doc, "constant_speed", false);
  if (path.loop) path.loop_duration = doc.member("duration").number();
  if (json_doc.contains("render")) {
    const JsonField render = doc.member("render");
    const json& r = render.object("an object with width, height, fps");
    if (r.contains("width")) path.width = pixels(render.member("width"));
    if (r.contains("height")) path.height = pixels(render.member("height"));
    if (r.contains("fps")) path.fps = positive(render.member("fps"), "frame rate");
  }
  const JsonField keys = doc.member("keyframes");
  keys.array("an array of keyframes");
  for (size_t i = 0; i < keys.value().size(); ++i) {
    const JsonField k = keys.element(i);
    k.object("an object with time, position, rotation_wxyz, fov_y_deg");
    CameraKey key;
    key.time = k.member("time").number();
    key.position = vector3(k.member("position"));
    const JsonField rot = k.member("rotation_wxyz");
    const std::vector<double> q = rot.numbers(4);
    key.rotation = unit_quaternion(rot, Eigen::Vector4d(q[0], q[1], q[2], q[3]));
    key.fov_y = fov_from_degrees(k.member("fov_y_deg"));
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

CameraPath read_nerfstudio(const json& json_doc, const std::string& name, const CameraPathIoOptions& opts) {
  const JsonField doc(json_doc, name);
  CameraPath path;
  if (json_doc.contains("render_width")) path.width = pixels(doc.member("render_width"));
  if (json_doc.contains("render_height")) path.height = pixels(doc.member("render_height"));
  if (json_doc.contains("fps")) path.fps = positive(doc.member("fps"), "frame rate");
  auto dense = json_doc.find("camera_path");
  auto keyframes = json_doc.find("keyframes");
  const bool has_dense = dense != json_doc.end() && dense->is_array() && !dense->empty();
  const bool has_keys = keyframes != json_doc.end() && keyframes->is_array() && !keyframes->empty();
  const bool use_keys = has_keys && (opts.nerfstudio_keyframes || !has_dense);
  if (!use_keys) {
    const JsonField frames = doc.member("camera_path", "expected the list of frames (or \"keyframes\")");
    if (!has_dense) frames.fail("expected a non-empty array of {camera_to_world, fov}");
    double fps = path.fps;
    if (!(fps > 0) && json_doc.contains("seconds")) {
      const double seconds = doc.member("seconds").number();
      if (seconds > 0) fps = double(dense->size()) / seconds;
    }
    if (!(fps > 0)) fps = opts.default_fps;
    path.fps = fps;
    for (size_t i = 0; i < dense->size(); ++i) {
      const JsonField c = frames.element(i);
      c.object("an object with camera_to_world and fov");
      const Pose p = matrix_pose(c.member("camera_to_world"));
      const double fov = fov_from_degrees(c.member("fov"));
      path.keys.push_back(CameraKey::from_pose(p, fov, double(i) / fps));
    }
    return path;
  }
  double default_transition = 0.5;
  if (json_doc.contains("default_transition_sec"))
    default_transition = positive(doc.member("default_transition_sec"), "number of seconds");
  path.loop = flag_or(doc, "is_cycle", false);
  const JsonField keys = doc.member("keyframes");
  std::vector<double> transition(keyframes->size(), default_transition);
  for (size_t i = 0; i < keyframes->size(); ++i) {
    const JsonField k = keys.element(i);
    k.object("an object with matrix and fov");
    const Pose p = matrix_pose(k.member("matrix"));
    const double fov = fov_from_degrees(k.value().contains("fov") ? k.member("fov") : doc.member("default_fov"));
    if (flag_or(k, "override_transition_enabled", false))
      if (const auto t = k.find("override_transition_sec")) transition[i] = positive(*t, "number of seconds");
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
    json e = {{"matrix", pose_to_flat_json(k.pose())}, {"fov", k.fov_y / kDeg}, {"aspect", aspect}};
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
    dense.push_back({{"camera_to_world", pose_to_flat_json(s.c2w)}, {"fov", s.fov_y / kDeg}, {"aspect", aspect}});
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

CameraPath read_ngp(const json& json_doc, const std::string& name, const CameraPathIoOptions& opts) {
  const JsonField doc(json_doc, name);
  const JsonField arr = doc.member("path");
  arr.array("an array of keyframes {R, T, fov}");
  if (!(opts.ngp.scale > 0)) throw_error(name, "scale", "the ngp space scale must be positive");
  CameraPath path;
  path.loop = flag_or(doc, "loop", false);
  const Eigen::Matrix3d P = ngp_axes();
  for (size_t i = 0; i < arr.value().size(); ++i) {
    const JsonField k = arr.element(i);
    k.object("an object with R, T and fov");
    const JsonField r = k.member("R");
    const std::vector<double> xyzw = r.numbers(4);
    const Eigen::Quaterniond q_ngp = unit_quaternion(r, Eigen::Vector4d(xyzw[3], xyzw[0], xyzw[1], xyzw[2]));
    const Eigen::Vector3d t_ngp = vector3(k.member("T"));
    const double fov = fov_from_degrees(k.member("fov"));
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

}  // namespace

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
}  // namespace pleno
