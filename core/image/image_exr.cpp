// EXR through OpenEXR, after core/image/exr_header_check.cpp has walked the header.
#include <ImfChannelList.h>
#include <ImfFrameBuffer.h>
#include <ImfHeader.h>
#include <ImfInputFile.h>
#include <ImfOutputFile.h>
#include <ImfVersion.h>
#include <Imath/half.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <functional>
#include <mutex>

#include "core/image/image_io_internal.h"
#include "core/util/error.h"
#include "core/util/file_util.h"

namespace pleno {
namespace image_detail {
namespace {

// OpenEXR checks these in every header it reads (Header::sanityCheck), before it allocates
// anything sized by the data window; set once, to the default limits.
void set_exr_header_limits() {
  static std::once_flag once;
  std::call_once(once, [] {
    const ImageLimits l;
    Imf::Header::setMaxImageSize(l.max_dimension, l.max_dimension);
    Imf::Header::setMaxTileSize(l.max_dimension, l.max_dimension);
  });
}

const char* channel_name_for(int c, int channels) {
  static const char* const kRgba[] = {"R", "G", "B", "A"};
  if (channels == 1) return "Y";
  if (channels == 2) return c == 0 ? "Y" : "A";
  return kRgba[c];
}

// Chooses which channels of an EXR to read from the header's channel names (throws to refuse).
using ExrChannelChooser = std::function<std::vector<std::string>(const std::vector<std::string>& names)>;

// Reads the channels `choose` picks from the header's channel names (in its order of return),
// after every header check, so nothing is allocated for a file that is refused.
ExrImage read_exr_channels(const std::string& path, const ImageLimits& limits, const ExrChannelChooser& choose) {
  check_exr_header(path, limits);
  set_exr_header_limits();
  ExrImage out;
  try {
    Imf::InputFile file(path.c_str());
    const Imf::Header& header = file.header();
    const Imath::Box2i dw = header.dataWindow();
    const int64_t w = int64_t(dw.max.x) - dw.min.x + 1, h = int64_t(dw.max.y) - dw.min.y + 1;
    check_size(path, w, h, limits);
    std::vector<std::string> all;
    for (auto it = header.channels().begin(); it != header.channels().end(); ++it) {
      if (it.channel().xSampling != 1 || it.channel().ySampling != 1)
        throw_error(path, std::string("channel ") + it.name(), "subsampled channels are not supported");
      all.push_back(it.name());
    }
    if (all.empty()) throw_error(path, "channels", "the file has no channels");
    const std::vector<std::string> names = choose(all);
    if (int64_t(names.size()) * w * h > limits.max_pixels * 4)
      throw_error(path, "channels", std::to_string(names.size()) + " channels exceed the memory limit");
    out.width = static_cast<int>(w);
    out.height = static_cast<int>(h);
    out.names = names;
    out.planes.resize(names.size());
    Imf::FrameBuffer fb;
    for (size_t c = 0; c < names.size(); ++c) {
      out.planes[c].assign(size_t(w) * size_t(h), 0.0f);
      fb.insert(names[c], Imf::Slice::Make(Imf::FLOAT, out.planes[c].data(), dw, sizeof(float), sizeof(float) * size_t(w)));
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

}  // namespace

ImageInfo probe_exr(const std::string& path, const ImageLimits& limits) {
  ImageInfo info;
  info.format = ImageFormat::kExr;
  check_exr_header(path, limits);
  set_exr_header_limits();
  int64_t w = 0, h = 0;
  try {
    Imf::InputFile file(path.c_str());
    const Imath::Box2i dw = file.header().dataWindow();
    w = int64_t(dw.max.x) - dw.min.x + 1;
    h = int64_t(dw.max.y) - dw.min.y + 1;
    int n = 0;
    bool half = true;
    for (auto it = file.header().channels().begin(); it != file.header().channels().end(); ++it, ++n)
      if (it.channel().type != Imf::HALF) half = false;
    info.channels = n;
    info.bits = half ? 16 : 32;
  } catch (const std::exception& e) {
    throw_error(path, "header", std::string("cannot read EXR header: ") + e.what());
  }
  check_size(path, w, h, limits);
  info.width = int(w);
  info.height = int(h);
  return info;
}

ImageF read_exr_colour(const std::string& path, const ImageLimits& limits) {
  // Colour: R,G,B or Y, plus A when present; other channels (depth, masks) are not read.
  const ExrImage exr = read_exr_channels(path, limits, [&](const std::vector<std::string>& names) {
    auto has = [&](const char* n) { return std::find(names.begin(), names.end(), n) != names.end(); };
    std::vector<std::string> pick;
    if (has("R") && has("G") && has("B"))
      pick = {"R", "G", "B"};
    else if (has("Y"))
      pick = {"Y"};
    else {
      std::string list;
      for (const std::string& n : names) list += (list.empty() ? "" : ", ") + n;
      throw_error(path, "channels", "expected R,G,B or Y colour channels; the file has " + list);
    }
    if (has("A")) pick.push_back("A");
    return pick;
  });
  const size_t nc = exr.names.size();
  ImageF img(exr.width, exr.height, static_cast<int>(nc));
  const size_t n = img.pixel_count();
  for (size_t c = 0; c < nc; ++c) {
    const std::vector<float>& plane = exr.planes[c];
    for (size_t i = 0; i < n; ++i) img.data[i * nc + c] = plane[i];
  }
  return img;
}

}  // namespace image_detail

using namespace image_detail;

int ExrImage::find(const std::string& name) const {
  for (size_t i = 0; i < names.size(); ++i)
    if (names[i] == name) return static_cast<int>(i);
  return -1;
}

ExrImage read_exr(const std::string& path, const ImageLimits& limits) {
  return read_exr_channels(path, limits, [](const std::vector<std::string>& names) { return names; });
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
