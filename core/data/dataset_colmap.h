#pragma once
// COLMAP sparse models (text and binary) with their image folder.
//
// Layouts accepted for a spec DIR (first match wins):
//   DIR/sparse/0/{cameras,images}.{bin,txt} + DIR/images/
//   DIR/sparse/{cameras,images}.{bin,txt}   + DIR/images/
//   DIR/{cameras,images}.{bin,txt}          + DIR/../images/ or DIR/../../images/ (DIR is the model)
// For each of cameras / images the .bin file is used when present, else the .txt. points3D is not
// read. Image names (relative to the image folder) may not be absolute or leave it.
//
// Camera models (COLMAP's parameter order):
//   SIMPLE_PINHOLE f cx cy                    -> kPinhole, fx = fy = f
//   PINHOLE        fx fy cx cy                -> kPinhole
//   SIMPLE_RADIAL  f cx cy k                  -> kOpenCV, k1 = k
//   RADIAL         f cx cy k1 k2              -> kOpenCV
//   OPENCV         fx fy cx cy k1 k2 p1 p2    -> kOpenCV
//   OPENCV_FISHEYE fx fy cx cy k1 k2 k3 k4    -> kFisheye (equidistant even with zero k)
// kOpenCV with all-zero coefficients becomes kPinhole. Other COLMAP models (FULL_OPENCV, FOV,
// *_RADIAL_FISHEYE, THIN_PRISM_FISHEYE) are read but refused when an image uses them. COLMAP's
// pixel convention (centre of the top-left pixel at (0.5, 0.5)) is Pleno's, so cx, cy are as stored.
//
// Poses: images hold world-to-camera q = (qw, qx, qy, qz) (normalised on load; zero refused) and
// t, OpenCV camera axes: x_cam = R(q) x_world + t. Camera-to-world = [R^T | -R^T t], converted
// to OpenGL axes (to_opengl), then the whole capture is normalised (normalise_capture in
// core/data/dataset_common.h, the documented equivalent of instant-ngp's colmap2nerf): mean camera up
// -> world +z, centre = the point closest to all optical axes (the camera centroid when the axes
// do not converge), mean camera distance 4 (as NeRF-synthetic); Dataset::aabb =
// [-1.515, 1.515]^3 * aabb_scale (instant-ngp's default scale 0.33 / offset 0.5 mapping), with
// aabb_scale = DatasetOptions::aabb_scale or kCaptureDefaultAabbScale (4). near = 0.
//
// Views are ordered by image name; every DatasetOptions::holdout_every-th is a test view.
// Errors (one line, naming the file and entry): truncated or malformed files, unknown camera
// models, duplicate ids, an image whose camera id is missing, a zero or non-finite quaternion,
// an image file that is missing or whose size differs from its camera's.
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "core/data/dataset.h"
#include "core/data/dataset_io.h"

namespace pleno {

// COLMAP's numeric model ids (binary files) and names (text files).
enum class ColmapModel : int {
  kSimplePinhole = 0,
  kPinhole = 1,
  kSimpleRadial = 2,
  kRadial = 3,
  kOpenCV = 4,
  kOpenCVFisheye = 5,
  kFullOpenCV = 6,
  kFov = 7,
  kSimpleRadialFisheye = 8,
  kRadialFisheye = 9,
  kThinPrismFisheye = 10,
};

struct ColmapCamera {
  uint32_t id = 0;
  ColmapModel model = ColmapModel::kPinhole;
  int width = 0, height = 0;   // pixels
  std::vector<double> params;  // COLMAP's order for the model
};

struct ColmapImage {
  uint32_t id = 0;
  Eigen::Vector4d qvec{1, 0, 0, 0};  // world-to-camera rotation (qw, qx, qy, qz), as stored
  Eigen::Vector3d tvec{0, 0, 0};     // world-to-camera translation, world units
  uint32_t camera_id = 0;
  std::string name;  // relative to the image folder
};

struct ColmapSparseModel {
  std::map<uint32_t, ColmapCamera> cameras;
  std::vector<ColmapImage> images;  // file order
};

// Model name <-> id; name_to_model returns false for an unknown name.
const char* colmap_model_name(ColmapModel m);
bool colmap_model_from_name(const std::string& name, ColmapModel* m);
// Parameter count of a model; -1 for an id COLMAP does not define.
int colmap_model_param_count(int model_id);

// Parsers; `path` is used in errors. Structural checks only (sizes, counts, ids, model ids);
// camera support and quaternions are checked when the dataset is built.
std::map<uint32_t, ColmapCamera> read_colmap_cameras_text(const std::string& path);
std::map<uint32_t, ColmapCamera> read_colmap_cameras_binary(const std::string& path);
std::vector<ColmapImage> read_colmap_images_text(const std::string& path);
std::vector<ColmapImage> read_colmap_images_binary(const std::string& path);
// The model in a folder: cameras.bin or cameras.txt, images.bin or images.txt.
ColmapSparseModel read_colmap_model(const std::string& model_dir);

// Pinhole/distortion parameters of a supported camera; `file`, `field` are used in errors.
Intrinsics colmap_intrinsics(const ColmapCamera& camera, const std::string& file, const std::string& field);
// OpenGL camera-to-world pose of an image (before normalisation).
Pose colmap_camera_to_world(const ColmapImage& image, const std::string& file, const std::string& field);

bool is_colmap_dataset(const std::string& spec);
Dataset load_colmap_dataset(const std::string& spec, const DatasetOptions& options = {});

}  // namespace pleno
