#pragma once
// Reading and writing images: PNG and JPEG through stb (decoders limited to those formats),
// EXR through OpenEXR. Sizes are checked from the header before any pixel allocation; every
// error names the file and what was expected.
#include <string>
#include <vector>

#include "core/image/image.h"

namespace pleno {

enum class ImageFormat { kUnknown, kPng, kJpeg, kExr };

struct ImageInfo {
  int width = 0, height = 0, channels = 0;
  int bits = 8;  // 8 or 16 for PNG/JPEG, 16 (half) or 32 for EXR
  ImageFormat format = ImageFormat::kUnknown;
};

// Checked from the header, before any pixel is allocated (OpenEXR's own header limits are set to
// the defaults as well).
struct ImageLimits {
  int64_t max_pixels = int64_t(1) << 27;  // ~134 M pixels (11585^2)
  int max_dimension = 1 << 15;
};

// Format from the file's first bytes (not its name).
ImageFormat sniff_image_format(const std::string& path);
// Reads only the header: size, channels, bit depth. Refuses sizes over `limits`, multi-part and
// deep EXR files.
ImageInfo probe_image(const std::string& path, const ImageLimits& limits = {});

// Any supported file as float. PNG/JPEG: stored values / 255 (or / 65535 for 16-bit), so sRGB
// stays sRGB; palette and grey PNGs expand to their stored channel count (1 grey, 2 grey+alpha,
// 3 RGB, 4 RGBA). EXR: R,G,B[,A] or Y[,A] as stored (linear); non-finite pixels are rejected.
ImageF read_image(const std::string& path, const ImageLimits& limits = {});
// PNG/JPEG as 8-bit (16-bit PNGs are rounded to 8 bits). EXR is refused (use read_image).
ImageU8 read_image_u8(const std::string& path, const ImageLimits& limits = {});
// 16-bit PNG as stored; 8-bit PNG/JPEG scaled by 257.
ImageU16 read_image_u16(const std::string& path, const ImageLimits& limits = {});

void write_png(const std::string& path, const ImageU8& img);
// PNG/JPEG files held in memory (images embedded in a glTF binary); `name` labels the errors.
std::vector<uint8_t> encode_png_bytes(const ImageU8& img, const std::string& name);
ImageU8 decode_image_u8(const std::vector<uint8_t>& bytes, const std::string& name, const ImageLimits& limits = {});
void write_png(const std::string& path, const ImageU16& img);
void write_jpeg(const std::string& path, const ImageU8& img, int quality = 92);
// By extension: .png (8-bit), .jpg/.jpeg, .exr (float, channels named R,G,B,A or Y).
void write_image(const std::string& path, const ImageF& img);

// EXR with arbitrary named channels, planar: planes[c][y * width + x].
struct ExrImage {
  int width = 0, height = 0;
  std::vector<std::string> names;
  std::vector<std::vector<float>> planes;
  int find(const std::string& name) const;  // -1 if absent
};
ExrImage read_exr(const std::string& path, const ImageLimits& limits = {});
// half = true stores 16-bit half floats, else 32-bit floats. Written to a temporary file and
// renamed, so a failed write never leaves a truncated file at `path`.
void write_exr(const std::string& path, const ExrImage& img, bool half = false);

// Interleaved RGBA/RGB/Y image + optional depth plane as an ExrImage (channel names R,G,B,A,Z).
ExrImage make_exr(const ImageF& img, const std::vector<float>* depth = nullptr);

}  // namespace pleno
