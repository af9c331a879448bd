#pragma once
// The one in-memory form every dataset becomes, whether loaded from disk (Blender, instant-ngp,
// nerfstudio, COLMAP) or generated (builtin:default).
#include <Eigen/Geometry>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "core/camera/camera.h"
#include "core/image/image.h"

namespace pleno {

struct View {
  std::string name;        // e.g. "train/r_0", used in reports and file names
  Intrinsics intrinsics;   // image size and lens
  Pose c2w;                // camera-to-world, OpenGL axes, world units
  // Exactly one of these holds the pixels: 8-bit sources stay 8-bit (compact), 16-bit/EXR are
  // float. Channels: 3 (RGB) or 4 (RGBA, straight alpha). Values as stored (sRGB for PNG/JPEG).
  ImageU8 image_u8;
  ImageF image_f;
  // Ground-truth depth when the source has it: [height * width], distance from the camera
  // centre along the pixel's unit ray direction, world units; +inf where the ray hits nothing.
  std::vector<float> depth;

  int width() const { return intrinsics.width; }
  int height() const { return intrinsics.height; }
  int channels() const { return image_u8.empty() ? image_f.channels : image_u8.channels; }
  // Pixel value as float in [0, 1] (channel c of pixel x, y).
  float value(int x, int y, int c) const {
    return image_u8.empty() ? image_f.at(x, y, c) : image_u8.at(x, y, c) * (1.0f / 255.0f);
  }
  // Where pixel x, y's values are stored (to prefetch them).
  const void* pixel_address(int x, int y) const {
    if (image_u8.empty()) return image_f.pixel(x, y);
    return image_u8.pixel(x, y);
  }
};

// How a dataset is loaded (load_dataset, core/data/dataset_io.h).
struct DatasetOptions {
  // Integer image downscale (1 = as stored). Images shrink by box filtering (RGBA: colour
  // averaged with alpha weights so it stays straight), focal lengths and principal points
  // scale by 1 / downscale, and a remainder of fewer than `downscale` pixels at the right/bottom
  // edge is dropped. The built-in scene renders directly at size / downscale instead.
  int downscale = 1;
  // Read ground-truth depth files when the dataset names them.
  bool load_depth = true;
  // Colour RGBA images are composited on (Dataset::background), linear RGB in [0, 1].
  Eigen::Vector3f background{1.0f, 1.0f, 1.0f};
  // Formats without a test split (instant-ngp, nerfstudio, COLMAP) move every holdout_every-th
  // frame (indices 0, 8, 16, ... in file order, COLMAP: image-name order) to the test split.
  // 0 keeps every frame for training. Blender datasets keep their own splits.
  int holdout_every = 8;
  // instant-ngp / nerfstudio: skip frames whose image file does not exist (captures pruned by
  // deleting blurry images but not their frames, as the instant-ngp fox), with one warning giving
  // the count and the first missing file; still an error when no frame's image exists. false
  // (the default, `--skip-missing` on the CLI sets it): a missing image is an error naming the
  // first one and the count. Blender and COLMAP always treat a missing image as an error.
  bool skip_missing_images = false;
  // Refuse a dataset whose decoded images (after downscale; 1 byte per channel for 8-bit sources,
  // 4 for float) would exceed this, checked from the image headers before any pixel is decoded.
  // Decoding briefly needs one more full-size image per worker thread on top.
  uint64_t max_image_bytes = uint64_t(8) << 30;
  // Scene box growth factor. 0: the dataset's own (instant-ngp "aabb_scale", default 1; COLMAP and
  // nerfstudio: kCaptureDefaultAabbScale in core/data/dataset_common.h). Ignored by Blender and
  // builtin scenes.
  double aabb_scale = 0.0;
};

struct Dataset {
  std::string source;  // path or "builtin:default"
  std::vector<View> train, val, test;
  // Scene bounds in world units: the region the field must represent.
  Eigen::AlignedBox3d aabb{Eigen::Vector3d(-1, -1, -1), Eigen::Vector3d(1, 1, 1)};
  // Colour RGBA images are composited on for evaluation (white, as the NeRF papers).
  Eigen::Vector3f background{1.0f, 1.0f, 1.0f};
  // aabb is this many times the side of the centred region holding the content (instant-ngp's
  // aabb_scale; 1 for a bounded object): the trainer gives the occupancy grid one cascade per
  // doubling and steps coarser outside the inner region.
  double aabb_scale = 1.0;
  // Near bound of rays, world units (rays start at max(near, entry into aabb)).
  double near = 0.0;
  // What load_dataset was given (snapshots record it, so a bake or the viewer reloads the same views).
  DatasetOptions options;

  bool empty() const { return train.empty(); }
};

}  // namespace pleno
