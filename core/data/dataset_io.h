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
#include <nlohmann/json.hpp>
#include <string>

#include "core/data/dataset.h"

namespace pleno {

// Dataset::options is set to `options`.
Dataset load_dataset(const std::string& spec, const DatasetOptions& options = {});

// What reloading a dataset the same way takes, as snapshots record it beside its source
// ("dataset_options"): downscale, holdout_every, skip_missing_images, aabb_scale. The others
// (depth, background, the memory budget) keep their defaults. From JSON: missing keys keep the
// defaults; a key of the wrong type or range is an error naming `file` and the key.
nlohmann::json dataset_options_json(const DatasetOptions& o);
DatasetOptions dataset_options_from_json(const nlohmann::json& j, const std::string& file);

// A dataset's source as a snapshot records it: paths absolute (a relative one would name another
// folder from another working directory), builtin specs as they are.
std::string snapshot_dataset_source(const std::string& source);

// The dataset a snapshot was trained on, in its config: "dataset" (snapshot_dataset_source) and
// "dataset_options" (dataset_options_json). record_dataset writes both keys; recorded_dataset
// reads them back (spec "" when the config names none; a key of the wrong type is an error naming
// `file`).
struct RecordedDataset {
  std::string spec;
  DatasetOptions options;
};
void record_dataset(const Dataset& data, nlohmann::json* config);
RecordedDataset recorded_dataset(const nlohmann::json& config, const std::string& file);
// Whether two specs name the same dataset: equal, or paths to the same existing folder or file.
bool same_dataset_source(const std::string& a, const std::string& b);

// Shrinks a view in place by an integer factor as DatasetOptions::downscale describes (image,
// depth and intrinsics). factor 1 is a no-op. Depth: mean of the finite depths in each block
// (+inf if none), so alpha > 0 <=> finite depth still holds when the images have alpha.
void downscale_view(View& view, int factor);

}  // namespace pleno
