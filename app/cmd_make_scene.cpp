// pleno make-scene OUT_DIR: renders the built-in scene and writes it in the Blender /
// NeRF-synthetic format, so any NeRF tool (and `pleno train OUT_DIR`) can read it; or, with
// --photos, as a capture without poses for `pleno import` (the true cameras beside it).
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <memory>

#include "app/commands.h"
#include "core/data/builtin_scene.h"
#include "core/data/dataset_blender.h"

namespace pleno::app {

namespace {
struct MakeSceneArgs {
  std::string out_dir;
  BuiltinSceneOptions scene;
  bool photos = false;
};
}  // namespace

Action add_make_scene_command(CLI::App& root) {
  CLI::App* sub = root.add_subcommand("make-scene",
                                      "Render the built-in scene and write it as a Blender/NeRF-synthetic dataset "
                                      "(transforms_train/test.json, RGBA PNGs, depth EXRs)");
  auto args = std::make_shared<MakeSceneArgs>();
  sub->add_option("OUT_DIR", args->out_dir, "Folder to write (created if missing; existing files are overwritten)")
      ->required();
  sub->add_option("--views", args->scene.train_views, "Number of train views (upper-hemisphere spiral)")
      ->check(CLI::Range(1, 100000))
      ->capture_default_str();
  sub->add_option("--test-views", args->scene.test_views, "Number of test views (orbit at 15-35 degrees elevation)")
      ->check(CLI::Range(0, 100000))
      ->capture_default_str();
  sub->add_option("--size", args->scene.size, "Image width and height in pixels")
      ->check(CLI::Range(8, 4096))
      ->capture_default_str();
  sub->add_option("--supersample", args->scene.supersample, "Antialiasing subsamples per pixel axis")
      ->check(CLI::Range(1, 16))
      ->capture_default_str();
  sub->add_option("--surround", args->scene.surround,
                  "Unbounded variant: the still life inside a textured sphere of this radius (>= 5; opaque RGB views)")
      ->check(CLI::Range(0.0, 1e6));
  sub->add_flag("--photos", args->photos,
                "Write the views as photos without poses for `pleno import` (OUT_DIR/images/NNNN.jpg, over white) and "
                "the true cameras as OUT_DIR/reference_transforms.json (for import --reference)");
  return [args] {
    const auto t0 = std::chrono::steady_clock::now();
    const Dataset ds = make_builtin_scene(args->scene);
    const auto t1 = std::chrono::steady_clock::now();
    if (args->photos) {
      const size_t n = write_photo_capture(ds, args->out_dir);
      const std::string dir = std::filesystem::path(args->out_dir).string();
      std::printf("wrote %zu photos of builtin:default to %s/images (%dx%d JPEG, no poses) and the true cameras to "
                  "%s/reference_transforms.json\n",
                  n, dir.c_str(), args->scene.size, args->scene.size, dir.c_str());
      std::printf("  import them with: pleno import %s/images --out DATASET --reference %s/reference_transforms.json\n",
                  dir.c_str(), dir.c_str());
      return 0;
    }
    write_blender_dataset(ds, args->out_dir);
    const auto t2 = std::chrono::steady_clock::now();
    const double render_s = std::chrono::duration<double>(t1 - t0).count();
    const double write_s = std::chrono::duration<double>(t2 - t1).count();
    const std::string dir = std::filesystem::path(args->out_dir).string();
    std::printf("wrote builtin:default to %s: %zu train + %zu test views, %dx%d RGBA PNG + Z-depth EXR\n", dir.c_str(),
                ds.train.size(), ds.test.size(), args->scene.size, args->scene.size);
    std::printf("  %s/transforms_train.json  (train/r_0.png .. r_%zu.png)\n", dir.c_str(), ds.train.size() - 1);
    if (!ds.test.empty())
      std::printf("  %s/transforms_test.json   (test/r_0.png .. r_%zu.png)\n", dir.c_str(), ds.test.size() - 1);
    std::printf("  rendered in %.2f s, written in %.2f s; train on it with: pleno train %s\n", render_s, write_s,
                dir.c_str());
    return 0;
  };
}

}  // namespace pleno::app
