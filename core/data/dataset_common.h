#pragma once
// Helpers shared by the dataset loaders (Blender, instant-ngp / nerfstudio transforms.json,
// COLMAP): JSON reading with errors that name the file and field, paths checked to stay inside
// the dataset folder, transform validation, image probing against the memory budget, pixel
// decoding, the every-8th-frame hold-out, and the normalisation of real captures.
//
// Every error goes through throw_error(file, field, message) so it reads as one line naming the
// file, the entry and what was expected.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "core/data/dataset.h"
#include "core/data/dataset_io.h"
#include "core/image/image_io.h"
#include "core/util/json.h"

namespace pleno {

// ---- JSON (checks: core/util/json.h's JsonField; matrices: core/camera/pose_json.h) ----

// Optional finite number: the frame's key wins over the top-level key. frame_field names the
// frame in errors ("frames[3]"). Errors name the field and what was expected. where (optional)
// receives the field the value came from ("frames[3].fl_x" or "fl_x"; the key when absent).
std::optional<double> number_key(const JsonFile& file, const nlohmann::json& frame, const std::string& frame_field,
                                 const char* key, std::string* where = nullptr);

// The frames array of a transforms file: present, an array, not empty.
const nlohmann::json& frames_array(const JsonFile& file);

// ---- paths ----

// `relative` (as written in `file` at `field`) resolved against dir. Refuses absolute paths and
// paths whose normal form starts with "..", so a dataset can never name a file outside its folder,
// and control characters (a NUL would cut the name short; a newline would split the error line).
std::filesystem::path checked_relative_path(const std::string& file, const std::string& field,
                                            const std::string& relative, const std::string& dir);
// Same for a JSON value, which must be a non-empty string.
std::filesystem::path checked_relative_path(const JsonFile& file, const std::string& field, const nlohmann::json& value,
                                            const std::string& dir);

// The Blender convention omits the extension ("./train/r_0"): tries the name as written, then
// with the extensions Pleno decodes. Errors list every candidate tried.
std::string find_image(const std::string& file, const std::string& field, const std::filesystem::path& p);
// The file find_image would return, or "" when none of the candidates exists.
std::string find_image_if_exists(const std::filesystem::path& p);

// ---- images ----

// One frame to decode, described before any pixel is read.
struct FrameSpec {
  std::string field;       // where it is declared, e.g. "frames[3]" or "image 7 (\"a.jpg\")"
  std::string name;        // View::name
  std::string image_path;  // resolved, exists
  std::string depth_path;  // resolved or empty
  Pose c2w;                // OpenGL camera-to-world
  ImageInfo info;          // from probe_image, filled by probe_frames
};

// One entry frames[index] of a transforms.json: checks it is an object with "file_path" and
// "transform_matrix", fills spec->field ("frames[i]") and spec->c2w, and returns the file_path
// entry and its path checked to stay inside dir (the image itself is not looked up).
struct FrameEntry {
  const nlohmann::json* file_path;
  std::filesystem::path path;
};
FrameEntry parse_frame_entry(const JsonFile& file, const nlohmann::json& frame, size_t index, const std::string& dir,
                             FrameSpec* spec);
// View::name of a frame: its file_path normalised, without extension ("./train/r_0.png" -> "train/r_0").
std::string frame_name(const nlohmann::json& file_path);

// Bytes a decoded image keeps in a View after downscaling: 8-bit sources stay 8-bit (1 byte per
// channel), 16-bit PNG and EXR become float (4 bytes); grey expands to RGB, grey+alpha to RGBA.
uint64_t kept_image_bytes(const ImageInfo& info, int downscale);

// Reads every frame's header (probe_image, no pixel decoding), in parallel; the first error by
// frame order is thrown. Then refuses the whole dataset when the kept pixels would exceed
// options.max_image_bytes, saying how much is needed and which --downscale would fit.
void probe_frames(const std::string& source, std::vector<FrameSpec>& frames, const DatasetOptions& options);

// Decodes the frame's image (and depth when load_depth and the frame names one) into v:
// 8-bit PNG/JPEG -> image_u8, 16-bit PNG / EXR -> image_f; grey -> RGB, grey+alpha -> RGBA.
void load_pixels(const FrameSpec& spec, bool load_depth, View* v);

// Decodes every spec's image into views[i] (no depth) and downscales it by `downscale`, in
// parallel; the first error by frame order is thrown.
void load_frames(const std::vector<FrameSpec>& specs, int downscale, std::vector<View>& views);

// Runs fn(i) for i in [0, n) on the global pool; rethrows the first exception by index, so the
// message does not depend on thread timing.
void parallel_for_each_index(int64_t n, const std::function<void(int64_t)>& fn);

// Intrinsics from the image size and the JSON keys fl_x, fl_y, camera_angle_x, camera_angle_y,
// cx, cy, w, h (frame keys override top-level ones; w/h, when given, must match the image).
// Pinhole; callers add distortion.
Intrinsics frame_intrinsics(const JsonFile& file, const nlohmann::json& frame, const std::string& field,
                            const std::string& image_path, int w, int h);

// ---- splits ----

// For formats without a test split: moves every `every`-th view (indices 0, every, 2 every, ...,
// the LLFF / mip-NeRF convention) from train to test, keeping order. No-op when every <= 0, when
// the dataset already has test views, or when fewer than 2 views exist (nothing left to train on).
void hold_out_test_views(Dataset& ds, int every);

// ---- scene box and normalisation ----

// instant-ngp's defaults for mapping NeRF-space points p to its unit-cube space: q = p * scale +
// offset (then an axis cycle, which leaves a cube unchanged).
inline constexpr double kNgpDefaultScale = 0.33;
inline constexpr double kNgpDefaultOffset = 0.5;

// The box instant-ngp trains in, in NeRF space (the poses as given): the unit cube [0, 1]^3 of
// ngp space grown by aabb_scale around its centre (0.5, 0.5, 0.5), mapped back by
// p = (q - offset) / scale per axis. Defaults give [-1.515, 1.515]^3; aabb_scale 4 gives a box 4x
// larger around the same centre.
Eigen::AlignedBox3d ngp_scene_box(double scale, const Eigen::Vector3d& offset, double aabb_scale);

// Mean camera distance from the scene centre after normalising a real capture; the NeRF-synthetic
// cameras sit at ~4.03 from the origin.
inline constexpr double kCaptureCameraRadius = 4.0;
// aabb_scale of normalised real captures (COLMAP, nerfstudio) unless DatasetOptions::aabb_scale
// says otherwise: the box half-size 4 * 1.515 = 6.06 encloses cameras at radius 4, as the fox
// capture's own aabb_scale 4 does.
inline constexpr double kCaptureDefaultAabbScale = 4.0;

// A similarity transform taking a real capture's world to a NeRF-like one, the documented
// equivalent of instant-ngp's colmap2nerf:
//   1. up: the mean of the cameras' up axes (OpenGL +y column) is rotated onto world +z;
//   2. centre: the point closest (least squares) to all optical axes, when the axes converge
//      (the smallest eigenvalue of mean(I - d d^T) >= 0.02, i.e. >~ 8 degrees of spread, and the
//      point lies in front of the cameras on average); otherwise the camera centroid;
//   3. scale: the mean camera distance from that centre becomes kCaptureCameraRadius.
// new_point = scale * rotation * (point - centre); camera rotations are premultiplied by rotation.
struct CaptureNormalisation {
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();  // input world units
  double scale = 1.0;
  bool centre_from_axes = false;  // false: the camera centroid was used

  Pose apply(const Pose& c2w) const;
};
// c2w: OpenGL camera-to-world poses (at least one).
CaptureNormalisation compute_capture_normalisation(const std::vector<Pose>& c2w);

// Applies compute_capture_normalisation to every view and sets aabb (the ngp default mapping
// grown by aabb_scale) and near = 0.
void normalise_capture(Dataset& ds, double aabb_scale);

}  // namespace pleno
