#pragma once
// Opening a dataset by name: the one entry point the CLI, the trainer and the viewer use.
//
// Accepted specs:
//   builtin:default[?key=value&...]   the generated scene (core/data/builtin_scene.h). Keys:
//       size=S (pixels, default 128), views=N (train views, default 100),
//       test_views=M (default 20), supersample=K (per pixel axis, default 3); refused outside
//       size 1..16384, views 1..100000, test_views 0..100000, supersample 1..16, or when the
//       images would exceed DatasetOptions::max_image_bytes. e.g. "builtin:default?size=64&views=40".
//   DIR or DIR/transforms_train.json  a Blender / NeRF-synthetic folder (core/data/dataset_blender.h).
//   DIR/transforms.json, DIR or FILE.json  an instant-ngp or nerfstudio transforms file
//       (core/data/dataset_transforms.h; the flavour is told apart by its keys).
//   DIR with DIR/sparse/0 (or DIR/sparse) + DIR/images, or the sparse model folder itself
//       a COLMAP text or binary model (core/data/dataset_colmap.h).
//   DIR with DIR/poses_bounds.npy + DIR/images (images_4, images_8)
//       an LLFF forward-facing capture (core/data/dataset_llff.h).
// Tried in this order; anything else is an error that lists these forms.
#include <cstdint>
#include <string>

#include "core/data/dataset.h"

namespace pleno {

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

Dataset load_dataset(const std::string& spec, const DatasetOptions& options = {});

// Shrinks a view in place by an integer factor as DatasetOptions::downscale describes (image,
// depth and intrinsics). factor 1 is a no-op. Depth: mean of the finite depths in each block
// (+inf if none), so alpha > 0 <=> finite depth still holds when the images have alpha.
void downscale_view(View& view, int factor);

}  // namespace pleno
