// Fuzz target: one image file through every decoder entry point Pleno calls (PNG and JPEG via
// stb, EXR via OpenEXR), with ImageLimits small enough that a header cannot ask for gigabytes.
#include "core/image_io.h"
#include "tests/fuzz/fuzz_targets.h"
#include "tests/fuzz/fuzz_util.h"

namespace pleno::fuzz {

int image_one_input(const uint8_t* data, size_t size) {
  static const std::string path = [] {
    quiet_logs();
    return (scratch_dir("image") / "input").string();
  }();
  ImageLimits limits;
  limits.max_pixels = int64_t(1) << 20;
  limits.max_dimension = 1 << 12;
  write_bytes(path, data, size);
  expect_only_pleno_errors("sniff_image_format", [&] { sniff_image_format(path); });
  ImageInfo info;
  expect_only_pleno_errors("probe_image", [&] { info = probe_image(path); });
  expect_only_pleno_errors("read_image", [&] { read_image(path, limits); });
  if (info.format == ImageFormat::kExr) {
    expect_only_pleno_errors("read_exr", [&] { read_exr(path, limits); });
  } else {
    expect_only_pleno_errors("read_image_u8", [&] { read_image_u8(path, limits); });
    expect_only_pleno_errors("read_image_u16", [&] { read_image_u16(path, limits); });
  }
  return 0;
}

}  // namespace pleno::fuzz
