#include "core/image/image.h"

#include <algorithm>
#include <cmath>

#include "core/util/error.h"
#include "third_party/stb_glue.h"

namespace pleno {

namespace {
template <class T, int kMax>
Image<T> quantise(const ImageF& img) {
  Image<T> out(img.width, img.height, img.channels);
  for (size_t i = 0; i < img.data.size(); ++i) {
    float v = img.data[i];
    v = std::isfinite(v) ? std::clamp(v, 0.0f, 1.0f) : 0.0f;
    out.data[i] = static_cast<T>(std::lround(v * kMax));
  }
  return out;
}
template <class T>
ImageF dequantise(const Image<T>& img, float scale) {
  ImageF out(img.width, img.height, img.channels);
  for (size_t i = 0; i < img.data.size(); ++i) out.data[i] = img.data[i] * scale;
  return out;
}
}  // namespace

ImageU8 to_u8(const ImageF& img) { return quantise<uint8_t, 255>(img); }
ImageU16 to_u16(const ImageF& img) { return quantise<uint16_t, 65535>(img); }
ImageF to_float(const ImageU8& img) { return dequantise(img, 1.0f / 255.0f); }
ImageF to_float(const ImageU16& img) { return dequantise(img, 1.0f / 65535.0f); }

ImageF resize(const ImageF& img, int width, int height) {
  if (width <= 0 || height <= 0) throw Error("resize: expected a positive target size");
  if (width == img.width && height == img.height) return img;
  ImageF out(width, height, img.channels);
  if (!stb::resize_float(img.data.data(), img.width, img.height, out.data.data(), width, height, img.channels))
    throw Error("resize: stb_image_resize failed");
  return out;
}

}  // namespace pleno
