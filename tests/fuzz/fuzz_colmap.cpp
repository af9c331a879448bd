// Fuzz target: a COLMAP sparse model (cameras + images, binary or text) loaded as a dataset,
// with valid fixture images beside it so well-formed models reach intrinsics, poses and the
// capture normalisation.
#include <algorithm>

#include "core/data/dataset_colmap.h"
#include "core/image/image.h"
#include "core/image/image_io.h"
#include "tests/fuzz/fuzz_targets.h"
#include "tests/fuzz/fuzz_util.h"

namespace pleno::fuzz {

int colmap_one_input(const uint8_t* data, size_t size) {
  static const std::filesystem::path dir = [] {
    quiet_logs();
    const std::filesystem::path d = scratch_dir("colmap") / "capture";
    write_fixture_images(d / "fixtures");
    std::filesystem::create_directories(d / "images");
    std::filesystem::copy_file(d / "fixtures/r_0.png", d / "images/a.png");
    std::filesystem::copy_file(d / "fixtures/r_2.jpg", d / "images/b.jpg");
    std::filesystem::copy_file(d / "fixtures/r_5.png", d / "images/c.png");
    std::filesystem::create_directories(d / "sparse/0");
    return d;
  }();
  if (size < 5) return 0;
  const uint8_t flags = data[0];
  const uint32_t declared = uint32_t(data[1]) | uint32_t(data[2]) << 8 | uint32_t(data[3]) << 16 |
                            uint32_t(data[4]) << 24;
  const size_t n_cameras = std::min<size_t>(declared, size - 5);
  const uint8_t* cameras = data + 5;
  const uint8_t* images = cameras + n_cameras;
  const size_t n_images = size - 5 - n_cameras;
  const std::filesystem::path model = dir / "sparse/0";
  const bool cameras_text = flags & 1, images_text = flags & 2;
  // The loader takes .bin over .txt, so the unused form is removed.
  remove_file(model / (cameras_text ? "cameras.bin" : "cameras.txt"));
  remove_file(model / (images_text ? "images.bin" : "images.txt"));
  write_bytes(model / (cameras_text ? "cameras.txt" : "cameras.bin"), cameras, n_cameras);
  write_bytes(model / (images_text ? "images.txt" : "images.bin"), images, n_images);
  DatasetOptions options;
  options.max_image_bytes = uint64_t(1) << 20;
  options.holdout_every = 2;
  expect_only_pleno_errors("load_colmap_dataset", [&] { load_colmap_dataset(dir.string(), options); });
  return 0;
}

}  // namespace pleno::fuzz
