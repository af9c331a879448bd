#pragma once
// The Blender / NeRF-synthetic dataset format (as in the original NeRF "nerf_synthetic" data):
//
//   DIR/transforms_{train,val,test}.json   {"camera_angle_x": radians, "frames": [
//        {"file_path": "./train/r_0",                  image path relative to DIR; extension
//                                                      optional (.png, then .jpg/.jpeg/.exr tried)
//         "transform_matrix": [[4 x 4]],               camera-to-world, OpenGL axes, last row 0 0 0 1
//         "depth_file_path": "./train/r_0_depth.exr"}  optional, Pleno's extension: single-channel
//      ]}                                              "Z" EXR, distance along the unit ray, +inf = miss
//   Optional keys, top level or per frame (per frame wins): "w", "h" (pixels, must match the
//   image), "camera_angle_y", "fl_x", "fl_y", "cx", "cy" (pixels; instant-ngp's names).
//
// Only transforms_train.json is required; val and test splits are loaded when present. The
// images of a split share one size, except frames with their own "w" and "h" keys.
// Images: 8-bit PNG/JPEG stay 8-bit (View::image_u8), 16-bit PNG and EXR become float
// (View::image_f); grey and grey+alpha expand to RGB and RGBA.
// Bounds: the usual NeRF-synthetic box, aabb = [-1.5, 1.5]^3, near = 0.
// Options: all splits' image headers are checked against DatasetOptions::max_image_bytes before
// any pixel is decoded; background is copied to Dataset::background. The splits are the file's
// own (no hold-out), and a missing image is always an error.
#include <string>

#include "core/data/dataset.h"
#include "core/data/dataset_io.h"

namespace pleno {

// Writes transforms_train.json plus transforms_test.json / transforms_val.json for the splits
// that have views (an empty split gets no file, and a stale one from an earlier write is removed:
// the format has no empty frame list). Images go to SPLIT/r_<i>.png (8-bit from image_u8, 16-bit
// from image_f), depth, for views that have it, to SPLIT/r_<i>_depth.exr. Views must be pinhole
// without distortion; intrinsics that camera_angle_x alone cannot express (fx != fy, off-centre
// principal point, per-view differences) are also written as fl_x/fl_y/cx/cy/w/h keys.
void write_blender_dataset(const Dataset& dataset, const std::string& dir);

Dataset load_blender_dataset(const std::string& dir, const DatasetOptions& options = {});

// The views as a capture without poses, what `pleno import` takes: every view (train, then val,
// then test) as an opaque photo DIR/images/NNNN.jpg (RGBA composited over white), plus the true
// cameras in DIR/reference_transforms.json (instant-ngp form: fl_x/fl_y/cx/cy/w/h and frames
// with file_path "images/NNNN.jpg" and the camera-to-world matrix, OpenGL axes), outside images/
// so the folder still imports as photos (`pleno import DIR/images --reference ...`). Pinhole
// views of one size only. Returns the number of photos written.
size_t write_photo_capture(const Dataset& dataset, const std::string& dir);

// True when dir contains transforms_train.json.
bool is_blender_dataset(const std::string& dir);

}  // namespace pleno
