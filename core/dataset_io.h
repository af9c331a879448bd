#pragma once
// Opening a dataset by name: the one entry point the CLI, the trainer and the viewer use.
//
// Accepted specs:
//   builtin:default[?key=value&...]   the generated scene (core/builtin_scene.h). Keys:
//       size=S (pixels, default 128), views=N (train views, default 100),
//       test_views=M (default 20), supersample=K (per pixel axis, default 3).
//       e.g. "builtin:default?size=64&views=40".
//   DIR or DIR/transforms_train.json  a Blender / NeRF-synthetic folder (core/dataset_blender.h).
// Anything else is an error that lists these forms.
#include <string>

#include "core/dataset.h"

namespace pleno {

struct DatasetOptions {
  // Integer image downscale (1 = as stored). Images shrink by box filtering (RGBA: colour
  // averaged with alpha weights so it stays straight), focal lengths and principal points
  // scale by 1 / downscale, and a remainder of fewer than `downscale` pixels at the right/bottom
  // edge is dropped. The built-in scene renders directly at size / downscale instead.
  int downscale = 1;
  // Read ground-truth depth files when the dataset names them.
  bool load_depth = true;
};

Dataset load_dataset(const std::string& spec, const DatasetOptions& options = {});

// Shrinks a view in place by an integer factor as DatasetOptions::downscale describes (image,
// depth and intrinsics). factor 1 is a no-op. Depth: mean of the finite depths in each block
// (+inf if none), so alpha > 0 <=> finite depth still holds when the images have alpha.
void downscale_view(View& view, int factor);

}  // namespace pleno
