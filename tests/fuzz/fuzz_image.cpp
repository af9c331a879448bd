// Fuzz targets: one image file through every decoder entry point Pleno calls, with ImageLimits
// small enough that a header cannot ask for gigabytes. Two targets, so each format gets the whole
// run: `image` for PNG and JPEG (stb), `exr` for OpenEXR.
#include <cstring>

#include "core/image/image_io.h"
#include "tests/fuzz/fuzz_targets.h"
#include "tests/fuzz/fuzz_util.h"

namespace pleno::fuzz {
namespace {

constexpr uint8_t kExrMagic[4] = {0x76, 0x2f, 0x31, 0x01};

void decode_everywhere(const std::string& path, const uint8_t* data, size_t size) {
  ImageLimits limits;
  // Large enough for every code path, small enough to keep each run in milliseconds.
  limits.max_pixels = int64_t(1) << 16;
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
}

bool is_exr(const uint8_t* data, size_t size) { return size >= 4 && std::memcmp(data, kExrMagic, 4) == 0; }

}  // namespace

int image_one_input(const uint8_t* data, size_t size) {
  static const std::string path = [] {
    quiet_logs();
    return (scratch_dir("image") / "input").string();
  }();
  if (is_exr(data, size)) return 0;  // the exr target's inputs
  decode_everywhere(path, data, size);
  return 0;
}

int exr_one_input(const uint8_t* data, size_t size) {
  static const std::string path = [] {
    quiet_logs();
    return (scratch_dir("exr") / "input.exr").string();
  }();
  if (!is_exr(data, size)) return 0;  // the image target's inputs
  decode_everywhere(path, data, size);
  return 0;
}

}  // namespace pleno::fuzz
