#include "core/data/import_transforms.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>
#include <set>

#include "core/util/error.h"
#include "core/util/json.h"
#include "core/util/log.h"

namespace pleno {

double choose_aabb_scale(const std::vector<Pose>& cameras, const std::vector<Eigen::Vector3d>& points) {
  double need = 0;  // half-size the box must reach
  for (const Pose& p : cameras) need = std::max(need, p.col(3).cwiseAbs().maxCoeff());
  if (!points.empty()) {
    std::vector<double> r;
    r.reserve(points.size());
    for (const auto& p : points) r.push_back(p.cwiseAbs().maxCoeff());
    const size_t k = std::min(r.size() - 1, size_t(std::floor(0.95 * double(r.size() - 1) + 0.5)));
    std::nth_element(r.begin(), r.begin() + long(k), r.end());
    need = std::max(need, r[k]);
  }
  const double unit = ngp_scene_box(kNgpDefaultScale, Eigen::Vector3d::Constant(kNgpDefaultOffset), 1.0).max().x();
  double s = 1;
  while (s < 128 && s * unit < need) s *= 2;
  return s;
}

ImportedScene build_imported_scene(const ColmapSparseModel& model, const std::vector<ColmapPoint>& points,
                                   const std::vector<std::string>& all_images, const std::string& images_subdir,
                                   const std::string& model_file, const std::string& ply_name) {
  ImportedScene s;
  std::vector<const ColmapImage*> images;
  for (const ColmapImage& im : model.images) images.push_back(&im);
  std::sort(images.begin(), images.end(), [](const ColmapImage* a, const ColmapImage* b) { return a->name < b->name; });
  std::set<std::string> reg;
  std::vector<Pose> c2w;
  for (const ColmapImage* im : images) {
    if (!model.cameras.count(im->camera_id))
      throw_error(model_file, "image " + std::to_string(im->id), "refers to a missing camera");
    c2w.push_back(colmap_camera_to_world(*im, model_file, "image " + std::to_string(im->id)));
    s.registered.push_back(im->name);
    s.intrinsics.push_back(colmap_intrinsics(model.cameras.at(im->camera_id), model_file,
                                             "camera " + std::to_string(im->camera_id)));
    reg.insert(im->name);
  }
  for (const std::string& n : all_images)
    if (!reg.count(n)) s.dropped.push_back(n);
  std::sort(s.dropped.begin(), s.dropped.end());
  if (c2w.empty()) throw_error(model_file, "", "the model has no registered images");

  s.normalisation = compute_capture_normalisation(c2w);
  for (Pose& p : c2w) p = s.normalisation.apply(p);
  s.cameras = c2w;
  for (const ColmapPoint& p : points) {
    s.points.push_back(s.normalisation.scale * (s.normalisation.rotation * (p.xyz - s.normalisation.centre)));
    s.colours.push_back({p.rgb[0], p.rgb[1], p.rgb[2]});
  }
  s.aabb_scale = choose_aabb_scale(c2w, s.points);

  std::set<uint32_t> used;
  for (const ColmapImage* im : images) used.insert(im->camera_id);
  auto put_intrinsics = [&](nlohmann::json& j, const ColmapCamera& cam, const std::string& field) {
    const Intrinsics k = colmap_intrinsics(cam, model_file, field);
    j["fl_x"] = k.fx;
    j["fl_y"] = k.fy;
    j["cx"] = k.cx;
    j["cy"] = k.cy;
    j["w"] = k.width;
    j["h"] = k.height;
    j["k1"] = k.distortion.k1;
    j["k2"] = k.distortion.k2;
    j["p1"] = k.distortion.p1;
    j["p2"] = k.distortion.p2;
    if (k.distortion.k3 != 0) j["k3"] = k.distortion.k3;
    if (k.distortion.k4 != 0) j["k4"] = k.distortion.k4;
    if (k.model == CameraModel::kFisheye) j["is_fisheye"] = true;
    j["camera_angle_x"] = 2.0 * std::atan(0.5 * k.width / k.fx);
    j["camera_angle_y"] = 2.0 * std::atan(0.5 * k.height / k.fy);
  };
  nlohmann::json& t = s.transforms;
  t = nlohmann::json::object();
  const bool shared = used.size() == 1;
  if (shared) put_intrinsics(t, model.cameras.at(*used.begin()), "camera " + std::to_string(*used.begin()));
  t["aabb_scale"] = s.aabb_scale;
  t["ply_file_path"] = ply_name;
  const CaptureNormalisation& n = s.normalisation;
  t["pleno_import"] = {
      {"normalisation",
       "mean camera up -> +Z; centre = point closest to the optical axes (else the camera centroid); mean camera "
       "distance 4; new = scale * R * (colmap - centre)"},
      {"centre_colmap", {n.centre.x(), n.centre.y(), n.centre.z()}},
      {"centre_from_optical_axes", n.centre_from_axes},
      {"scale", n.scale},
      {"rotation", {{n.rotation(0, 0), n.rotation(0, 1), n.rotation(0, 2)},
                    {n.rotation(1, 0), n.rotation(1, 1), n.rotation(1, 2)},
                    {n.rotation(2, 0), n.rotation(2, 1), n.rotation(2, 2)}}},
      {"registered", s.registered.size()},
      {"dropped", s.dropped},
  };
  nlohmann::json frames = nlohmann::json::array();
  for (size_t i = 0; i < images.size(); ++i) {
    nlohmann::json f;
    f["file_path"] = images_subdir.empty() ? images[i]->name : images_subdir + "/" + images[i]->name;
    nlohmann::json m = nlohmann::json::array();
    for (int r = 0; r < 3; ++r) m.push_back({c2w[i](r, 0), c2w[i](r, 1), c2w[i](r, 2), c2w[i](r, 3)});
    m.push_back({0.0, 0.0, 0.0, 1.0});
    f["transform_matrix"] = m;
    f["colmap_im_id"] = images[i]->id;
    if (!shared) put_intrinsics(f, model.cameras.at(images[i]->camera_id), "camera " + std::to_string(images[i]->camera_id));
    frames.push_back(f);
  }
  t["frames"] = frames;
  return s;
}

std::string dataset_point_cloud_path(const std::string& source) {
  namespace fs = std::filesystem;
  std::error_code ec;
  fs::path file(source);
  if (fs::is_directory(file, ec)) file /= "transforms.json";
  if (file.extension() != ".json" || !fs::is_regular_file(file, ec)) return "";
  try {
    const JsonFile f = read_json(file.string());
    const auto it = f.doc.find("ply_file_path");
    if (it == f.doc.end() || !it->is_string() || it->get<std::string>().empty()) return "";
    if (f.doc.contains("camera_model")) return "";
    const fs::path ply(it->get<std::string>());
    return (ply.is_absolute() ? ply : file.parent_path() / ply).lexically_normal().string();
  } catch (const std::exception&) {
    return "";
  }
}

}  // namespace pleno
