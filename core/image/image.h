#pragma once
// Interleaved images: data[(y * width + x) * channels + c], row 0 at the top.
#include <cstdint>
#include <string>
#include <vector>

namespace pleno {

template <class T>
struct Image {
  int width = 0, height = 0, channels = 0;
  std::vector<T> data;

  Image() = default;
  Image(int w, int h, int c, T fill = T{}) : width(w), height(h), channels(c), data(size_t(w) * h * c, fill) {}
  bool empty() const { return data.empty(); }
  size_t pixel_count() const { return size_t(width) * height; }
  T& at(int x, int y, int c = 0) { return data[(size_t(y) * width + x) * channels + c]; }
  const T& at(int x, int y, int c = 0) const { return data[(size_t(y) * width + x) * channels + c]; }
  T* pixel(int x, int y) { return &data[(size_t(y) * width + x) * channels]; }
  const T* pixel(int x, int y) const { return &data[(size_t(y) * width + x) * channels]; }
};

using ImageU8 = Image<uint8_t>;
using ImageU16 = Image<uint16_t>;
using ImageF = Image<float>;

// Conversions. Values are clamped to [0, 1] and rounded when quantising.
ImageU8 to_u8(const ImageF& img);
ImageU16 to_u16(const ImageF& img);
ImageF to_float(const ImageU8& img);
ImageF to_float(const ImageU16& img);

// Resampled copy (stb_image_resize); channels kept.
ImageF resize(const ImageF& img, int width, int height);

}  // namespace pleno
