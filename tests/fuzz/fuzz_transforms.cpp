// Fuzz target: transforms.json as the instant-ngp / nerfstudio loader and the Blender loader
// read it. Only the JSON is fuzzed; the images it may name are the valid fixtures (fuzz_util.h),
// so inputs that name them get past image loading into intrinsics, poses and the scene box.
#include "core/data/dataset_blender.h"
#include "core/data/dataset_transforms.h"
#include "tests/fuzz/fuzz_targets.h"
#include "tests/fuzz/fuzz_util.h"

namespace pleno::fuzz {

int transforms_one_input(const uint8_t* data, size_t size) {
  static const std::filesystem::path dir = [] {
    quiet_logs();
    const std::filesystem::path d = scratch_dir("transforms") / "dataset";
    write_fixture_images(d);
    return d;
  }();
  DatasetOptions options;
  options.max_image_bytes = uint64_t(1) << 20;  // the fixtures need < 1 KiB
  options.holdout_every = 3;
  write_bytes(dir / "transforms.json", data, size);
  write_bytes(dir / "transforms_train.json", data, size);
  expect_only_pleno_errors("load_transforms_dataset", [&] { load_transforms_dataset(dir.string(), options); });
  expect_only_pleno_errors("load_blender_dataset", [&] { load_blender_dataset(dir.string(), options); });
  return 0;
}

}  // namespace pleno::fuzz
