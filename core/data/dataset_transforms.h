#pragma once
// Single-file `transforms.json` datasets: instant-ngp and nerfstudio.
//
// The spec is a folder containing transforms.json, or the path of the JSON file itself (any
// *.json except Blender's transforms_{train,val,test}.json). Image paths ("file_path") are
// relative to the JSON's folder and may not leave it; an omitted extension is tried as
// .png/.jpg/.jpeg/.exr. Frames: {"file_path", "transform_matrix": 4x4 camera-to-world, OpenGL
// axes (as NeRF), last row 0 0 0 1}. Images: 8-bit PNG/JPEG stay 8-bit, 16-bit PNG / EXR become
// float. Images may differ in size from frame to frame when each frame's intrinsics are its own.
// A frame whose image file does not exist is an error naming the first such frame and how many
// there are, unless DatasetOptions::skip_missing_images (`--skip-missing` on the CLI) skips them
// with one warning: captures are pruned by deleting blurry images but not their frames, e.g. the
// instant-ngp fox lists 67 frames for 50 images. Empty, truncated or undecodable images are errors.
//
// Flavour, told apart by keys: a top-level "camera_model" or "applied_transform" means
// nerfstudio, anything else is read as instant-ngp.
//
// instant-ngp keys, top level or per frame (per frame wins):
//   fl_x, fl_y, cx, cy (pixels), w, h (pixels, must match the image), camera_angle_x/_y
//   (radians; used when fl_x / fl_y are absent), k1 k2 k3 k4 p1 p2 (radial-tangential,
//   CameraModel::kOpenCV, see core/camera/camera.h), is_fisheye (true: CameraModel::kFisheye,
//   equidistant, k1..k4). All-zero distortion without is_fisheye gives kPinhole.
//   Top level only: aabb_scale (default 1), scale (default 0.33), offset (number or [3],
//   default 0.5), aabb ([[min xyz], [max xyz]] in NeRF space; replaces scale and offset as
//   instant-ngp does: scale = 1 / longest side, offset = 0.5 - centre * scale).
//   Poses are used as given (Pleno's world = the file's NeRF space). The scene box is the one
//   instant-ngp trains in, expressed in that space: instant-ngp maps p to p * scale + offset
//   (then cycles the axes, which leaves a cube unchanged) and uses the unit cube grown by
//   aabb_scale around (0.5, 0.5, 0.5), so Dataset::aabb = [(0.5 - aabb_scale / 2 - offset) / scale,
//   (0.5 + aabb_scale / 2 - offset) / scale] per axis (ngp_scene_box, core/data/dataset_common.h):
//   defaults give [-1.515, 1.515]^3, aabb_scale 4 a box 4x larger with the same centre.
//   DatasetOptions::aabb_scale > 0 replaces the file's aabb_scale. near = 0.
//   Ignored: depth keys (instant-ngp depth PNGs), sharpness, ftheta / other lens keys.
//
// nerfstudio keys: camera_model PINHOLE / OPENCV / OPENCV_FISHEYE (missing: OPENCV, i.e. pinhole
//   when no distortion is given), fl_x fl_y cx cy w h and k1 k2 k3 k4 p1 p2, top level or per
//   frame. PINHOLE refuses non-zero distortion; OPENCV_FISHEYE uses k1..k4 (p1, p2 must be 0).
//   applied_transform (3x4 or 4x4) is the transform nerfstudio already applied to the original
//   (COLMAP) world to get the poses in the file: it is validated and otherwise ignored, because
//   the poses in the file are the ones to use. Those poses are in the capture's arbitrary scale,
//   so, as nerfstudio's own parser does, they are normalised (normalise_capture in
//   core/data/dataset_common.h: up -> +z, centre at the point closest to the optical axes, mean camera
//   distance 4, box = [-1.515, 1.515]^3 * aabb_scale with default kCaptureDefaultAabbScale).
//   Ignored: mask_path, depth_file_path, ply_file_path, train/val/test_filenames.
//
// Neither flavour has splits: every DatasetOptions::holdout_every-th frame (file order) becomes a
// test view.
#include <nlohmann/json_fwd.hpp>
#include <string>

#include "core/data/dataset.h"
#include "core/data/dataset_io.h"

namespace pleno {

enum class TransformsFlavour { kInstantNgp, kNerfstudio };

// By keys, as the header comment says. doc: the parsed top-level object.
TransformsFlavour detect_transforms_flavour(const nlohmann::json& doc);

// True for a folder containing transforms.json, or a *.json file that is not a Blender split file.
bool is_transforms_dataset(const std::string& spec);

Dataset load_transforms_dataset(const std::string& spec, const DatasetOptions& options = {});

}  // namespace pleno
