#include "core/data/dataset_transforms.h"

#include <chrono>
#include <cmath>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "core/data/dataset_common.h"
#include "core/util/error.h"
#include "core/util/log.h"

namespace fs = std::filesystem;
using json = nlohmann::json;

namespace pleno {
namespace {

std::string json_path_of(const std::string& spec) {
  std::error_code ec;
  if (fs::is_directory(spec, ec)) return (fs::path(spec) / "transforms.json").string();
  return spec;
}

bool is_blender_split_file(const fs::path& p) {
  const std::string n = p.filename().string();
  return n == "transforms_train.json" || n == "transforms_val.json" || n == "transforms_test.json";
}

// Distortion keys k1..k4, p1, p2 (frame wins), finite numbers, default 0.
Distortion read_distortion(const JsonFile& file, const json& frame, const std::string& field) {
  Distortion d;
  d.k1 = number_key(file, frame, field, "k1").value_or(0);
  d.k2 = number_key(file, frame, field, "k2").value_or(0);
  d.k3 = number_key(file, frame, field, "k3").value_or(0);
  d.k4 = number_key(file, frame, field, "k4").value_or(0);
  d.p1 = number_key(file, frame, field, "p1").value_or(0);
  d.p2 = number_key(file, frame, field, "p2").value_or(0);
  return d;
}

// A boolean key that instant-ngp files write as true/false or 0/1; the frame's wins.
bool bool_key(const JsonFile& file, const json& frame, const std::string& field, const char* key) {
  for (const JsonField& obj : {JsonField(frame, file.path, field), JsonField(file)})
    if (obj.value().is_object() && obj.value().contains(key)) return obj.member(key).flag();
  return false;
}

// Lens for one frame. w, h: the image size from its header.
Intrinsics lens_intrinsics(const JsonFile& file, TransformsFlavour flavour, const std::string& camera_model,
                           const json& frame, const std::string& field, const std::string& image_path, int w, int h) {
  Intrinsics k = frame_intrinsics(file, frame, field, image_path, w, h);
  k.distortion = read_distortion(file, frame, field);
  if (flavour == TransformsFlavour::kInstantNgp) {
    if (bool_key(file, frame, field, "is_fisheye")) {
      k.model = CameraModel::kFisheye;  // equidistant even without coefficients
      k.distortion.p1 = k.distortion.p2 = 0;
    } else {
      k.model = k.distortion.is_zero() ? CameraModel::kPinhole : CameraModel::kOpenCV;
    }
    return k;
  }
  if (camera_model == "PINHOLE") {
    if (!k.distortion.is_zero())
      throw_error(file.path, "camera_model",
                  "PINHOLE with non-zero distortion coefficients; expected OPENCV for a distorted camera");
    k.model = CameraModel::kPinhole;
  } else if (camera_model == "OPENCV") {
    k.model = k.distortion.is_zero() ? CameraModel::kPinhole : CameraModel::kOpenCV;
  } else {  // OPENCV_FISHEYE
    if (k.distortion.p1 != 0 || k.distortion.p2 != 0)
      throw_error(file.path, field + ".p1",
                  "OPENCV_FISHEYE has no tangential terms; expected p1 = p2 = 0 (coefficients k1..k4)");
    k.model = CameraModel::kFisheye;
  }
  return k;
}

// A 3x4 or 4x4 matrix of finite numbers (nerfstudio's applied_transform).
void validate_applied_transform(const JsonFile& file, const json& m) {
  const std::string f = "applied_transform";
  if (!m.is_array() || (m.size() != 3 && m.size() != 4))
    throw_error(file.path, f, "expected a 3x4 or 4x4 matrix (array of 3 or 4 rows)");
  for (size_t r = 0; r < m.size(); ++r) {
    if (!m[r].is_array() || m[r].size() != 4)
      throw_error(file.path, f, "expected rows of 4 numbers; row " + std::to_string(r) + " is not");
    for (const json& v : m[r])
      if (!v.is_number() || !std::isfinite(v.get<double>()))
        throw_error(file.path, f, "expected finite numbers in row " + std::to_string(r));
  }
}

// instant-ngp's scene box in NeRF space from scale / offset / aabb / aabb_scale.
Eigen::AlignedBox3d ngp_box_from_keys(const JsonFile& file, const DatasetOptions& options, double* aabb_scale_out) {
  const json none = json::object();
  double scale = number_key(file, none, "", "scale").value_or(kNgpDefaultScale);
  if (!(scale > 0)) throw_error(file.path, "scale", strprintf("expected a positive number, got %g", scale));
  Eigen::Vector3d offset = Eigen::Vector3d::Constant(kNgpDefaultOffset);
  if (auto it = file.doc.find("offset"); it != file.doc.end()) {
    if (it->is_number()) {
      offset.setConstant(it->get<double>());
    } else if (it->is_array() && it->size() == 3) {
      for (int i = 0; i < 3; ++i) {
        if (!(*it)[i].is_number()) throw_error(file.path, "offset", "expected a number or an array of 3 numbers");
        offset[i] = (*it)[i].get<double>();
      }
    } else {
      throw_error(file.path, "offset", "expected a number or an array of 3 numbers, got " + it->dump());
    }
    if (!offset.allFinite()) throw_error(file.path, "offset", "expected finite numbers");
  }
  if (auto it = file.doc.find("aabb"); it != file.doc.end()) {
    Eigen::Vector3d lo, hi;
    const bool shape_ok = it->is_array() && it->size() == 2 && (*it)[0].is_array() && (*it)[0].size() == 3 &&
                          (*it)[1].is_array() && (*it)[1].size() == 3;
    if (!shape_ok) throw_error(file.path, "aabb", "expected [[min x, min y, min z], [max x, max y, max z]]");
    for (int i = 0; i < 3; ++i) {
      if (!(*it)[0][i].is_number() || !(*it)[1][i].is_number())
        throw_error(file.path, "aabb", "expected numbers in [[min x, min y, min z], [max x, max y, max z]]");
      lo[i] = (*it)[0][i].get<double>();
      hi[i] = (*it)[1][i].get<double>();
    }
    if (!lo.allFinite() || !hi.allFinite() || (hi - lo).minCoeff() <= 0)
      throw_error(file.path, "aabb", "expected finite corners with max > min on every axis");
    scale = 1.0 / (hi - lo).maxCoeff();
    offset = Eigen::Vector3d::Constant(0.5) - 0.5 * (lo + hi) * scale;
  }
  double aabb_scale = number_key(file, none, "", "aabb_scale").value_or(1.0);
  if (!(aabb_scale > 0))
    throw_error(file.path, "aabb_scale", strprintf("expected a positive number, got %g", aabb_scale));
  if (options.aabb_scale > 0) aabb_scale = options.aabb_scale;
  *aabb_scale_out = aabb_scale;
  return ngp_scene_box(scale, offset, aabb_scale);
}

}  // namespace

TransformsFlavour detect_transforms_flavour(const json& doc) {
  return doc.is_object() && (doc.contains("camera_model") || doc.contains("applied_transform"))
             ? TransformsFlavour::kNerfstudio
             : TransformsFlavour::kInstantNgp;
}

bool is_transforms_dataset(const std::string& spec) {
  std::error_code ec;
  const fs::path p(spec);
  if (fs::is_directory(p, ec)) return fs::is_regular_file(p / "transforms.json", ec);
  return p.extension() == ".json" && !is_blender_split_file(p) && fs::is_regular_file(p, ec);
}

Dataset load_transforms_dataset(const std::string& spec, const DatasetOptions& options) {
  const auto t0 = std::chrono::steady_clock::now();
  if (options.downscale < 1)
    throw_error(spec, "downscale", "expected an integer factor >= 1, got " + std::to_string(options.downscale));
  const std::string path = json_path_of(spec);
  const std::string dir = fs::path(path).has_parent_path() ? fs::path(path).parent_path().string() : ".";
  const JsonFile file = read_json(path);
  const TransformsFlavour flavour = detect_transforms_flavour(file.doc);
  const json& frames = frames_array(file);

  std::string camera_model = "OPENCV";
  if (flavour == TransformsFlavour::kNerfstudio) {
    if (auto it = file.doc.find("camera_model"); it != file.doc.end()) {
      if (!it->is_string()) throw_error(file.path, "camera_model", "expected a string, got " + it->dump());
      camera_model = it->get<std::string>();
      if (camera_model != "PINHOLE" && camera_model != "OPENCV" && camera_model != "OPENCV_FISHEYE")
        throw_error(file.path, "camera_model",
                    "\"" + camera_model + "\" is not supported; expected PINHOLE, OPENCV or OPENCV_FISHEYE");
    }
    if (auto it = file.doc.find("applied_transform"); it != file.doc.end()) validate_applied_transform(file, *it);
  }

  std::vector<FrameSpec> specs(frames.size());
  std::vector<size_t> frame_of;  // index into frames of each kept spec
  size_t missing = 0;
  std::string first_missing_field, first_missing;
  for (size_t i = 0; i < frames.size(); ++i) {
    const json& f = frames[i];
    FrameSpec& s = specs[frame_of.size()];
    const FrameEntry entry = parse_frame_entry(file, f, i, dir, &s);
    s.image_path = find_image_if_exists(entry.path);
    if (s.image_path.empty()) {
      if (missing++ == 0) {
        first_missing_field = s.field + ".file_path";
        first_missing = entry.path.string();
      }
      continue;
    }
    s.name = frame_name(*entry.file_path);
    frame_of.push_back(i);
  }
  specs.resize(frame_of.size());
  if (missing > 0 && !options.skip_missing_images)
    throw_error(file.path, first_missing_field,
                strprintf("image not found: %s (%zu of the %zu frames' images are missing); expected every frame's "
                          "image beside the JSON, or --skip-missing (DatasetOptions::skip_missing_images) to use only "
                          "the frames whose image exists",
                          first_missing.c_str(), missing, frames.size()));
  if (specs.empty())
    throw_error(file.path, "frames",
                strprintf("none of the %zu frames' images exists (first: %s = %s); expected image files beside the JSON",
                          frames.size(), first_missing_field.c_str(), first_missing.c_str()));
  if (missing > 0)
    log_warn(strprintf("%s: skipped %zu of %zu frames whose image does not exist (first: %s = %s)", path.c_str(), missing,
                       frames.size(), first_missing_field.c_str(), first_missing.c_str()));
  probe_frames(path, specs, options);

  // Intrinsics from the headers, so size and lens errors come before any decoding.
  std::vector<View> views(specs.size());
  for (size_t i = 0; i < specs.size(); ++i) {
    views[i].name = specs[i].name;
    views[i].c2w = specs[i].c2w;
    views[i].intrinsics = lens_intrinsics(file, flavour, camera_model, frames[frame_of[i]], specs[i].field,
                                          specs[i].image_path, specs[i].info.width, specs[i].info.height);
  }
  load_frames(specs, options.downscale, views);

  Dataset ds;
  ds.source = spec;
  ds.background = options.background;
  ds.train = std::move(views);
  if (flavour == TransformsFlavour::kInstantNgp) {
    ds.aabb = ngp_box_from_keys(file, options, &ds.aabb_scale);
    ds.near = 0.0;
  } else {
    normalise_capture(ds, options.aabb_scale > 0 ? options.aabb_scale : kCaptureDefaultAabbScale);
  }
  hold_out_test_views(ds, options.holdout_every);
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  log_info(strprintf("%s: %s transforms, %zu train + %zu test views, box [%g, %g] x [%g, %g] x [%g, %g], %.2f s",
                     path.c_str(), flavour == TransformsFlavour::kNerfstudio ? "nerfstudio" : "instant-ngp",
                     ds.train.size(), ds.test.size(), ds.aabb.min().x(), ds.aabb.max().x(), ds.aabb.min().y(),
                     ds.aabb.max().y(), ds.aabb.min().z(), ds.aabb.max().z(), secs));
  return ds;
}

}  // namespace pleno
