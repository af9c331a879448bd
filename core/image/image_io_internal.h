#pragma once
// What the image_io files share (core/image/image_io.cpp dispatches by format and checks sizes;
// image_png_jpeg.cpp, image_exr.cpp and exr_header_check.cpp do the formats). Not for callers
// outside core/image.
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "core/image/image_io.h"

namespace pleno::image_detail {

// Format from a file's first bytes.
ImageFormat sniff_bytes(const uint8_t* p, size_t n);
// Refuses a size outside `limits` (or not positive), naming the file.
void check_size(const std::string& path, int64_t w, int64_t h, const ImageLimits& limits);
// The message for a file that is no supported image.
std::string unrecognised_image(bool empty);

// PNG / JPEG (stb decoders, libpng and stb encoders).
ImageInfo probe_png_jpeg(const std::string& path, const ImageLimits& limits);
ImageF read_png_jpeg(const std::string& path, const ImageLimits& limits);

// EXR (OpenEXR, after check_exr_header).
ImageInfo probe_exr(const std::string& path, const ImageLimits& limits);
ImageF read_exr_colour(const std::string& path, const ImageLimits& limits);
// Walks an EXR header before OpenEXR sees it: every attribute within the file, sizes consistent
// with their types, the image within limits and its offset table within the file. Multi-part and
// deep files are refused. Throws pleno::Error naming the file and the attribute.
void check_exr_header(const std::string& path, const ImageLimits& limits);

}  // namespace pleno::image_detail
