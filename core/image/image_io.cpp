#include "core/image/image_io.h"

#include <algorithm>
#include <cctype>
#include <cstring>
#include <filesystem>

#include "core/image/image_io_internal.h"
#include "core/util/error.h"
#include "core/util/file_util.h"
#include "core/util/log.h"

namespace pleno {
namespace image_detail {
namespace {

constexpr uint8_t kPngMagic[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1A, '\n'};
constexpr uint8_t kExrMagic[4] = {0x76, 0x2f, 0x31, 0x01};

}  // namespace

ImageFormat sniff_bytes(const uint8_t* p, size_t n) {
  if (n >= 8 && std::memcmp(p, kPngMagic, 8) == 0) return ImageFormat::kPng;
  if (n >= 3 && p[0] == 0xFF && p[1] == 0xD8 && p[2] == 0xFF) return ImageFormat::kJpeg;
  if (n >= 4 && std::memcmp(p, kExrMagic, 4) == 0) return ImageFormat::kExr;
  return ImageFormat::kUnknown;
}

void check_size(const std::string& path, int64_t w, int64_t h, const ImageLimits& limits) {
  if (w <= 0 || h <= 0) throw_error(path, "size", strprintf("expected a positive width and height, got %lldx%lld", (long long)w, (long long)h));
  if (w > limits.max_dimension || h > limits.max_dimension || w * h > limits.max_pixels)
    throw_error(path, "size",
                strprintf("image of %lldx%lld", (long long)w, (long long)h) + " exceeds the limit of " +
                    std::to_string(limits.max_dimension) + " per side and " + std::to_string(limits.max_pixels) +
                    " pixels");
}

std::string unrecognised_image(bool empty) {
  return empty ? "empty file: not a PNG, JPEG or EXR image" : "not a PNG, JPEG or EXR file (unrecognised signature)";
}

}  // namespace image_detail

using namespace image_detail;

ImageFormat sniff_image_format(const std::string& path) {
  std::vector<uint8_t> head = read_file_prefix(path, 8);
  return sniff_bytes(head.data(), head.size());
}

ImageInfo probe_image(const std::string& path, const ImageLimits& limits) {
  std::vector<uint8_t> head = read_file_prefix(path, 8);
  const ImageFormat format = sniff_bytes(head.data(), head.size());
  if (format == ImageFormat::kExr) return probe_exr(path, limits);
  if (format == ImageFormat::kUnknown) throw_error(path, "", unrecognised_image(head.empty()));
  return probe_png_jpeg(path, limits);
}

ImageF read_image(const std::string& path, const ImageLimits& limits) {
  std::vector<uint8_t> head = read_file_prefix(path, 8);
  if (sniff_bytes(head.data(), head.size()) == ImageFormat::kExr) return read_exr_colour(path, limits);
  return read_png_jpeg(path, limits);
}

void write_image(const std::string& path, const ImageF& img) {
  std::string ext = std::filesystem::path(path).extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), ::tolower);
  if (ext == ".png")
    write_png(path, to_u8(img));
  else if (ext == ".jpg" || ext == ".jpeg")
    write_jpeg(path, to_u8(img));
  else if (ext == ".exr")
    write_exr(path, make_exr(img));
  else
    throw_error(path, "extension", "expected .png, .jpg or .exr");
}

}  // namespace pleno
