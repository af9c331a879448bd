#include "core/image_io.h"

#include <ImfChannelList.h>
#include <ImfFrameBuffer.h>
#include <ImfHeader.h>
#include <ImfInputFile.h>
#include <ImfOutputFile.h>
#include <ImfVersion.h>
#include <Imath/half.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <memory>

#include "core/crc32.h"
#include "core/error.h"
#include "core/file_util.h"
#include "core/log.h"
#include "third_party/stb_glue.h"

namespace pleno {
namespace {

constexpr uint8_t kPngMagic[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1A, '\n'};
constexpr uint8_t kExrMagic[4] = {0x76, 0x2f, 0x31, 0x01};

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

struct StbDeleter {
  void operator()(void* p) const { stb::free_pixels(p); }
};

// Decodes PNG/JPEG bytes with the header checked first. Returns 8- or 16-bit samples.
template <class T>
Image<T> decode_stb(const std::string& path, const std::vector<uint8_t>& bytes, const ImageLimits& limits) {
  ImageFormat f = sniff_bytes(bytes.data(), bytes.size());
  if (f == ImageFormat::kExr) throw_error(path, "", "is an EXR file; expected PNG or JPEG here");
  if (f == ImageFormat::kUnknown) throw_error(path, "", "not a PNG, JPEG or EXR file (unrecognised signature)");
  stb::Info info = stb::info_from_memory(bytes.data(), bytes.size());
  if (!info.ok) throw_error(path, "header", std::string("cannot decode: ") + stb::failure_reason());
  check_size(path, info.width, info.height, limits);
  int w = 0, h = 0, c = 0;
  Image<T> img;
  if constexpr (sizeof(T) == 1) {
    std::unique_ptr<uint8_t, StbDeleter> px(stb::load_8(bytes.data(), bytes.size(), &w, &h, &c));
    if (!px) throw_error(path, "pixels", std::string("cannot decode: ") + stb::failure_reason());
    img = Image<T>(w, h, c);
    std::memcpy(img.data.data(), px.get(), img.data.size());
  } else {
    std::unique_ptr<uint16_t, StbDeleter> px(stb::load_16(bytes.data(), bytes.size(), &w, &h, &c));
    if (!px) throw_error(path, "pixels", std::string("cannot decode: ") + stb::failure_reason());
    img = Image<T>(w, h, c);
    std::memcpy(img.data.data(), px.get(), img.data.size() * 2);
  }
  return img;
}

void write_u16_be(std::vector<uint8_t>& out, uint32_t v) {
  out.push_back(uint8_t(v >> 24));
  out.push_back(uint8_t(v >> 16));
  out.push_back(uint8_t(v >> 8));
  out.push_back(uint8_t(v));
}

void png_chunk(std::vector<uint8_t>& out, const char type[4], const uint8_t* data, size_t n) {
  write_u16_be(out, static_cast<uint32_t>(n));
  size_t start = out.size();
  out.insert(out.end(), type, type + 4);
  out.insert(out.end(), data, data + n);
  write_u16_be(out, crc32(out.data() + start, n + 4));
}

const char* channel_name_for(int c, int channels) {
  static const char* const kRgba[] = {"R", "G", "B", "A"};
  if (channels == 1) return "Y";
  if (channels == 2) return c == 0 ? "Y" : "A";
  return kRgba[c];
}

}  // namespace

ImageFormat sniff_image_format(const std::string& path) {
  std::vector<uint8_t> head = read_file_prefix(path, 8);
  return sniff_bytes(head.data(), head.size());
}

ImageInfo probe_image(const std::string& path) {
  ImageInfo info;
  std::vector<uint8_t> head = read_file_prefix(path, 8);
  info.format = sniff_bytes(head.data(), head.size());
  if (info.format == ImageFormat::kExr) {
    try {
      Imf::InputFile file(path.c_str());
      const Imath::Box2i dw = file.header().dataWindow();
      info.width = dw.max.x - dw.min.x + 1;
      info.height = dw.max.y - dw.min.y + 1;
      int n = 0;
      bool half = true;
      for (auto it = file.header().channels().begin(); it != file.header().channels().end(); ++it, ++n)
        if (it.channel().type != Imf::HALF) half = false;
      info.channels = n;
      info.bits = half ? 16 : 32;
    } catch (const std::exception& e) {
      throw_error(path, "header", std::string("cannot read EXR header: ") + e.what());
    }
    return info;
  }
  if (info.format == ImageFormat::kUnknown) throw_error(path, "", "not a PNG, JPEG or EXR file (unrecognised signature)");
  std::vector<uint8_t> bytes = read_file_bytes(path);
  stb::Info si = stb::info_from_memory(bytes.data(), bytes.size());
  if (!si.ok) throw_error(path, "header", std::string("cannot decode: ") + stb::failure_reason());
  info.width = si.width;
  info.height = si.height;
  info.channels = si.channels;
  info.bits = si.is_16_bit ? 16 : 8;
  return info;
}

ImageU8 read_image_u8(const std::string& path, const ImageLimits& limits) {
  std::vector<uint8_t> bytes = read_file_bytes(path);
  return decode_stb<uint8_t>(path, bytes, limits);
}

ImageU16 read_image_u16(const std::string& path, const ImageLimits& limits) {
  std::vector<uint8_t> bytes = read_file_bytes(path);
  return decode_stb<uint16_t>(path, bytes, limits);
}

ImageF read_image(const std::string& path, const ImageLimits& limits) {
  std::vector<uint8_t> head = read_file_prefix(path, 8);
  ImageFormat f = sniff_bytes(head.data(), head.size());
  if (f == ImageFormat::kExr) {
    ExrImage exr = read_exr(path, limits);
    std::vector<int> idx;
    int r = exr.find("R"), g = exr.find("G"), b = exr.find("B"), a = exr.find("A"), y = exr.find("Y");
    if (r >= 0 && g >= 0 && b >= 0)
      idx = {r, g, b};
    else if (y >= 0)
      idx = {y};
    else
      throw_error(path, "channels", "expected R,G,B or Y channels");
    if (a >= 0) idx.push_back(a);
    ImageF img(exr.width, exr.height, static_cast<int>(idx.size()));
    const size_t n = img.pixel_count();
    for (size_t c = 0; c < idx.size(); ++c) {
      const std::vector<float>& plane = exr.planes[idx[c]];
      for (size_t i = 0; i < n; ++i) img.data[i * idx.size() + c] = plane[i];
    }
    return img;
  }
  std::vector<uint8_t> bytes = read_file_bytes(path);
  stb::Info si = stb::info_from_memory(bytes.data(), bytes.size());
  if (si.ok && si.is_16_bit) return to_float(decode_stb<uint16_t>(path, bytes, limits));
  return to_float(decode_stb<uint8_t>(path, bytes, limits));
}

void write_png(const std::string& path, const ImageU8& img) {
  if (img.empty() || img.channels < 1 || img.channels > 4) throw_error(path, "", "cannot write an empty image or one with other than 1-4 channels");
  ensure_parent_dir(path);
  if (!stb::write_png_8(path.c_str(), img.width, img.height, img.channels, img.data.data()))
    throw_error(path, "", std::string("cannot write PNG: ") + std::strerror(errno));
}

void write_png(const std::string& path, const ImageU16& img) {
  if (img.empty() || img.channels < 1 || img.channels > 4) throw_error(path, "", "cannot write an empty image or one with other than 1-4 channels");
  // Raw scanlines, filter type 0, big-endian samples.
  const size_t row = size_t(img.width) * img.channels * 2 + 1;
  std::vector<uint8_t> raw(row * img.height);
  for (int y = 0; y < img.height; ++y) {
    uint8_t* dst = raw.data() + row * y;
    *dst++ = 0;
    const uint16_t* src = img.pixel(0, y);
    for (int i = 0; i < img.width * img.channels; ++i) {
      *dst++ = uint8_t(src[i] >> 8);
      *dst++ = uint8_t(src[i] & 0xFF);
    }
  }
  if (raw.size() > 0x7fffffff) throw_error(path, "size", "image too large for the 16-bit PNG writer");
  int zlen = 0;
  std::unique_ptr<uint8_t, StbDeleter> z(stb::zlib_compress(raw.data(), static_cast<int>(raw.size()), &zlen));
  if (!z) throw_error(path, "", "zlib compression failed");
  static const uint8_t kColorType[5] = {0, 0, 4, 2, 6};
  std::vector<uint8_t> ihdr;
  write_u16_be(ihdr, img.width);
  write_u16_be(ihdr, img.height);
  ihdr.push_back(16);
  ihdr.push_back(kColorType[img.channels]);
  ihdr.push_back(0);
  ihdr.push_back(0);
  ihdr.push_back(0);
  std::vector<uint8_t> out(kPngMagic, kPngMagic + 8);
  png_chunk(out, "IHDR", ihdr.data(), ihdr.size());
  png_chunk(out, "IDAT", z.get(), static_cast<size_t>(zlen));
  png_chunk(out, "IEND", nullptr, 0);
  write_file_atomic(path, out.data(), out.size());
}

void write_jpeg(const std::string& path, const ImageU8& img, int quality) {
  if (img.empty() || img.channels < 1 || img.channels > 4) throw_error(path, "", "cannot write an empty image or one with other than 1-4 channels");
  ensure_parent_dir(path);
  if (!stb::write_jpeg(path.c_str(), img.width, img.height, img.channels, img.data.data(), quality))
    throw_error(path, "", std::string("cannot write JPEG: ") + std::strerror(errno));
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

int ExrImage::find(const std::string& name) const {
  for (size_t i = 0; i < names.size(); ++i)
    if (names[i] == name) return static_cast<int>(i);
  return -1;
}

ExrImage read_exr(const std::string& path, const ImageLimits& limits) {
  std::vector<uint8_t> head = read_file_prefix(path, 8);
  if (head.size() < 8 || sniff_bytes(head.data(), head.size()) != ImageFormat::kExr)
    throw_error(path, "", "not an OpenEXR file (bad magic number)");
  int version = int(head[4]) | (int(head[5]) << 8) | (int(head[6]) << 16) | (int(head[7]) << 24);
  if (Imf::isMultiPart(version)) throw_error(path, "", "multi-part EXR files are not supported; expected a single-part image");
  if (Imf::isNonImage(version)) throw_error(path, "", "deep EXR files are not supported; expected a flat image");
  ExrImage out;
  try {
    Imf::InputFile file(path.c_str());
    const Imf::Header& header = file.header();
    const Imath::Box2i dw = header.dataWindow();
    const int64_t w = int64_t(dw.max.x) - dw.min.x + 1, h = int64_t(dw.max.y) - dw.min.y + 1;
    check_size(path, w, h, limits);
    out.width = static_cast<int>(w);
    out.height = static_cast<int>(h);
    int n_channels = 0;
    for (auto it = header.channels().begin(); it != header.channels().end(); ++it) ++n_channels;
    if (n_channels == 0) throw_error(path, "channels", "the file has no channels");
    if (int64_t(n_channels) * w * h > limits.max_pixels * 4)
      throw_error(path, "channels", std::to_string(n_channels) + " channels exceed the memory limit");
    Imf::FrameBuffer fb;
    for (auto it = header.channels().begin(); it != header.channels().end(); ++it) {
      if (it.channel().xSampling != 1 || it.channel().ySampling != 1)
        throw_error(path, std::string("channel ") + it.name(), "subsampled channels are not supported");
      out.names.push_back(it.name());
      out.planes.emplace_back(size_t(w * h), 0.0f);
      float* base = out.planes.back().data() - (int64_t(dw.min.x) + int64_t(dw.min.y) * w);
      fb.insert(it.name(), Imf::Slice(Imf::FLOAT, reinterpret_cast<char*>(base), sizeof(float), sizeof(float) * w));
    }
    file.setFrameBuffer(fb);
    file.readPixels(dw.min.y, dw.max.y);
  } catch (const Error&) {
    throw;
  } catch (const std::exception& e) {
    throw_error(path, "", std::string("cannot read EXR: ") + e.what());
  }
  for (size_t c = 0; c < out.planes.size(); ++c)
    for (float v : out.planes[c])
      if (!std::isfinite(v) && out.names[c] != "Z" && out.names[c] != "depth" && out.names[c] != "Z.depth")
        throw_error(path, "channel " + out.names[c], "contains a non-finite value; expected finite pixels");
  return out;
}

void write_exr(const std::string& path, const ExrImage& img, bool half) {
  if (img.width <= 0 || img.height <= 0 || img.names.empty() || img.names.size() != img.planes.size())
    throw_error(path, "", "cannot write an empty EXR image or one with mismatched channel names");
  const size_t n = size_t(img.width) * img.height;
  for (const auto& p : img.planes)
    if (p.size() != n) throw_error(path, "", "channel plane size does not match width x height");
  ensure_parent_dir(path);
  const std::string tmp = temp_path_for(path);
  try {
    Imf::Header header(img.width, img.height);
    Imf::FrameBuffer fb;
    std::vector<std::vector<Imath::half>> halves;
    if (half) halves.resize(img.planes.size());
    for (size_t c = 0; c < img.planes.size(); ++c) {
      // Depth stays 32-bit: half precision would quantise it and overflow beyond 65504.
      const bool store_half = half && img.names[c] != "Z";
      header.channels().insert(img.names[c], Imf::Channel(store_half ? Imf::HALF : Imf::FLOAT));
      if (store_half) {
        halves[c].resize(n);
        for (size_t i = 0; i < n; ++i) halves[c][i] = Imath::half(img.planes[c][i]);
        fb.insert(img.names[c], Imf::Slice(Imf::HALF, reinterpret_cast<char*>(halves[c].data()), sizeof(Imath::half),
                                           sizeof(Imath::half) * img.width));
      } else {
        fb.insert(img.names[c], Imf::Slice(Imf::FLOAT, const_cast<char*>(reinterpret_cast<const char*>(img.planes[c].data())),
                                           sizeof(float), sizeof(float) * img.width));
      }
    }
    {
      Imf::OutputFile file(tmp.c_str(), header);
      file.setFrameBuffer(fb);
      file.writePixels(img.height);
    }
    commit_temp_file(tmp, path);
  } catch (const Error&) {
    std::remove(tmp.c_str());
    throw;
  } catch (const std::exception& e) {
    std::remove(tmp.c_str());
    throw_error(path, "", std::string("cannot write EXR: ") + e.what());
  }
}

ExrImage make_exr(const ImageF& img, const std::vector<float>* depth) {
  ExrImage exr;
  exr.width = img.width;
  exr.height = img.height;
  const size_t n = img.pixel_count();
  for (int c = 0; c < img.channels; ++c) {
    exr.names.push_back(channel_name_for(c, img.channels));
    std::vector<float> plane(n);
    for (size_t i = 0; i < n; ++i) plane[i] = img.data[i * img.channels + c];
    exr.planes.push_back(std::move(plane));
  }
  if (depth) {
    exr.names.push_back("Z");
    exr.planes.push_back(*depth);
  }
  return exr;
}

}  // namespace pleno
