#pragma once
// The last stage of `pleno import`: a COLMAP sparse model becomes an instant-ngp style
// transforms.json plus the sparse points, in one normalised world.
//
// Normalisation (compute_capture_normalisation in core/data/dataset_common.h, the same the COLMAP
// and nerfstudio loaders apply, written down there): the mean camera up axis is rotated onto
// world +Z; the centre is the point closest to all optical axes (the point the cameras look at;
// the camera centroid when the axes do not converge); the scale puts the cameras at a mean
// distance kCaptureCameraRadius (4) from it. The sparse points get the same transform.
//
// aabb_scale (choose_aabb_scale): the smallest power of two in 1..128 whose instant-ngp box
// (half-size 1.515 * aabb_scale around the origin, ngp_scene_box) holds every camera centre and
// the 95th percentile of the points' L-infinity norms (stray points far out are COLMAP outliers
// and sky; the box need not chase them). The loaders read the file back with that box.
//
// The file is the instant-ngp flavour (no "camera_model" key, so Pleno's loader uses the poses as
// written; instant-ngp and nerfstudio read it too): OpenGL camera-to-world "transform_matrix" per
// frame, intrinsics fl_x fl_y cx cy w h and OPENCV distortion k1 k2 p1 p2 at the top level when
// every image shares one camera, per frame otherwise; "aabb_scale"; "ply_file_path" naming the
// points (nerfstudio's key). Frames are in image-name order; only registered images appear.
#include <Eigen/Core>
#include <array>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/data/colmap_model_io.h"
#include "core/data/dataset_common.h"

namespace pleno {

double choose_aabb_scale(const std::vector<Pose>& cameras, const std::vector<Eigen::Vector3d>& points);

struct ImportedScene {
  CaptureNormalisation normalisation;
  double aabb_scale = 1;
  nlohmann::json transforms;  // the transforms.json document
  std::vector<Eigen::Vector3d> points;  // normalised
  std::vector<std::array<uint8_t, 3>> colours;
  std::vector<std::string> registered;  // image names, sorted
  // Per registered image (registered order): camera-to-world in the normalised world (OpenGL
  // axes, as in transforms.json) and its camera.
  std::vector<Pose> cameras;
  std::vector<Intrinsics> intrinsics;
  std::vector<std::string> dropped;     // input images COLMAP did not register, sorted
};

// images_subdir: the folder (relative to the dataset) holding the images, e.g. "images".
// all_images: every image name given to COLMAP (to list the dropped ones). model_file names the
// model in errors.
ImportedScene build_imported_scene(const ColmapSparseModel& model, const std::vector<ColmapPoint>& points,
                                   const std::vector<std::string>& all_images, const std::string& images_subdir,
                                   const std::string& model_file, const std::string& ply_name = "sparse_points.ply");

// The sparse point cloud that belongs to a dataset, for a viewer to draw: the "ply_file_path" of
// a transforms.json (source: the file or its folder), resolved beside it. "" when the dataset has
// none, or when its poses are not used as written (a nerfstudio "camera_model" file, whose loader
// re-normalises the cameras, so the points would be in another frame). Never throws.
std::string dataset_point_cloud_path(const std::string& source);

}  // namespace pleno
