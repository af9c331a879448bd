// PNG and JPEG: decoded by stb (third_party/stb_glue.h, decoders limited to these two), PNG
// written by libpng, JPEG by stb; both written to memory or a temporary file first, so a failed
// write never leaves a truncated file.
#include <png.h>

#include <algorithm>
#include <bit>
#include <cctype>
#include <cerrno>
#include <csetjmp>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <memory>

#include "core/image/image_io_internal.h"
#include "core/util/error.h"
#include "core/util/file_util.h"
#include "core/util/log.h"
#include "third_party/stb_glue.h"

namespace pleno {
namespace image_detail {
namespace {

uint32_t read_u32_be(const uint8_t* p) {
  return (uint32_t(p[0]) << 24) | (uint32_t(p[1]) << 16) | (uint32_t(p[2]) << 8) | uint32_t(p[3]);
}

// A PNG is complete when its chunks, each within the file, lead to IEND. Empty when complete,
// else what is wrong.
std::string png_truncation(const std::vector<uint8_t>& b) {
  size_t pos = 8;
  while (pos + 8 <= b.size()) {
    const uint64_t len = read_u32_be(&b[pos]);
    std::string type(reinterpret_cast<const char*>(&b[pos + 4]), 4);
    if (!std::all_of(type.begin(), type.end(), [](char ch) { return std::isalpha(static_cast<unsigned char>(ch)); }))
      type = "next";  // not a chunk name: never copy raw bytes into a message
    if (len + 12 > b.size() - pos) return "truncated: the file ends inside its " + type + " chunk";
    if (type == "IEND") return "";
    pos += size_t(len) + 12;
  }
  return "truncated: the file ends before its IEND chunk";
}

// A JPEG is complete when an end-of-image marker follows the first start-of-scan. Marker
// segments before it are skipped by their lengths (so an EXIF thumbnail's own markers do not
// count); in entropy-coded data 0xFF is always followed by 0x00 or a marker, so FF D9 there is EOI.
std::string jpeg_truncation(const std::vector<uint8_t>& b) {
  size_t pos = 2;
  bool scan = false;
  while (pos + 4 <= b.size()) {
    if (b[pos] != 0xFF) return "";  // malformed: left to the decoder to report
    const uint8_t m = b[pos + 1];
    if (m == 0xFF) {  // fill byte
      ++pos;
      continue;
    }
    if (m == 0x01 || (m >= 0xD0 && m <= 0xD8)) {  // standalone markers
      pos += 2;
      continue;
    }
    if (m == 0xD9) return "";
    const size_t len = (size_t(b[pos + 2]) << 8) | b[pos + 3];
    pos += 2 + len;
    if (m == 0xDA) {
      scan = true;
      break;
    }
  }
  if (!scan) return "truncated: the file ends before its image data (no start-of-scan marker)";
  for (size_t i = pos; i + 1 < b.size(); ++i)
    if (b[i] == 0xFF && b[i + 1] == 0xD9) return "";
  return "truncated: no end-of-image marker after the image data";
}

[[noreturn]] void stb_failure(const std::string& path, const char* field) {
  throw_error(path, field, std::string("cannot decode (") + stb::failure_reason() + "); expected a valid PNG or JPEG file");
}


// A PNG's size straight from its IHDR chunk, so an oversized image is reported as such (stb's
// own limit only says "too large").
void check_png_header_size(const std::string& path, const std::vector<uint8_t>& b, const ImageLimits& limits) {
  if (b.size() >= 24 && sniff_bytes(b.data(), b.size()) == ImageFormat::kPng && std::memcmp(&b[12], "IHDR", 4) == 0)
    check_size(path, read_u32_be(&b[16]), read_u32_be(&b[20]), limits);
}

struct StbDeleter {
  void operator()(void* p) const { stb::free_pixels(p); }
};

// Decodes PNG/JPEG bytes with the header checked first. Returns 8- or 16-bit samples.
template <class T>
Image<T> decode_stb(const std::string& path, const std::vector<uint8_t>& bytes, const ImageLimits& limits) {
  ImageFormat f = sniff_bytes(bytes.data(), bytes.size());
  if (f == ImageFormat::kExr) throw_error(path, "", "is an EXR file; expected PNG or JPEG here");
  if (f == ImageFormat::kUnknown)
    throw_error(path, "", unrecognised_image(bytes.empty()));
  stb::Info info = stb::info_from_memory(bytes.data(), bytes.size());
  check_png_header_size(path, bytes, limits);
  if (!info.ok) stb_failure(path, "header");
  check_size(path, info.width, info.height, limits);
  // Incomplete files are refused with a message that says so: stb accepts a PNG cut inside or
  // before its IEND chunk, and reports a cut-off JPEG only as a decoding error ("bad huffman
  // code" and the like).
  const std::string cut = f == ImageFormat::kPng ? png_truncation(bytes) : jpeg_truncation(bytes);
  if (!cut.empty()) throw_error(path, "pixels", cut + "; expected a complete file");
  int w = 0, h = 0, c = 0;
  Image<T> img;
  if constexpr (sizeof(T) == 1) {
    std::unique_ptr<uint8_t, StbDeleter> px(stb::load_8(bytes.data(), bytes.size(), &w, &h, &c));
    if (!px) stb_failure(path, "pixels");
    img = Image<T>(w, h, c);
    std::memcpy(img.data.data(), px.get(), img.data.size());
  } else {
    std::unique_ptr<uint16_t, StbDeleter> px(stb::load_16(bytes.data(), bytes.size(), &w, &h, &c));
    if (!px) stb_failure(path, "pixels");
    img = Image<T>(w, h, c);
    std::memcpy(img.data.data(), px.get(), img.data.size() * 2);
  }
  return img;
}

ImageF decode_float(const std::string& path, const std::vector<uint8_t>& bytes, const ImageLimits& limits) {
  stb::Info si = stb::info_from_memory(bytes.data(), bytes.size());
  if (si.ok && si.is_16_bit) return to_float(decode_stb<uint16_t>(path, bytes, limits));
  return to_float(decode_stb<uint8_t>(path, bytes, limits));
}

// ---- PNG writing (libpng, into memory) ----

struct PngSink {
  std::vector<uint8_t>* out = nullptr;
  char message[256] = {0};
};

void png_sink_write(png_structp png, png_bytep data, png_size_t n) {
  auto* sink = static_cast<PngSink*>(png_get_io_ptr(png));
  try {
    sink->out->insert(sink->out->end(), data, data + n);
  } catch (const std::exception&) {
    png_error(png, "out of memory");
  }
}

void png_sink_flush(png_structp) {}

[[noreturn]] void png_sink_error(png_structp png, png_const_charp message) {
  auto* sink = static_cast<PngSink*>(png_get_error_ptr(png));
  std::snprintf(sink->message, sizeof(sink->message), "%s", message);
  png_longjmp(png, 1);
}

void png_sink_warning(png_structp, png_const_charp) {}

// libpng reports errors by longjmp, so this frame holds only what survives one: the sink is on
// the heap (its message is written after setjmp), the row pointers are made before it.
// Returns "" or libpng's message.
template <class T>
std::string png_encode(const Image<T>& img, std::vector<uint8_t>* out) {
  static const int kColorType[5] = {0, PNG_COLOR_TYPE_GRAY, PNG_COLOR_TYPE_GRAY_ALPHA, PNG_COLOR_TYPE_RGB,
                                    PNG_COLOR_TYPE_RGB_ALPHA};
  const auto sink = std::make_unique<PngSink>();
  sink->out = out;
  std::vector<png_bytep> rows(size_t(img.height));
  for (int y = 0; y < img.height; ++y)
    rows[size_t(y)] = reinterpret_cast<png_bytep>(const_cast<T*>(img.pixel(0, y)));
  png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, sink.get(), png_sink_error, png_sink_warning);
  if (!png) return "cannot create the PNG writer";
  png_infop info = png_create_info_struct(png);
  if (!info) {
    png_destroy_write_struct(&png, nullptr);
    return "cannot create the PNG writer";
  }
  if (setjmp(png_jmpbuf(png))) {
    png_destroy_write_struct(&png, &info);
    return sink->message;
  }
  png_set_write_fn(png, sink.get(), png_sink_write, png_sink_flush);
  png_set_IHDR(png, info, png_uint_32(img.width), png_uint_32(img.height), int(8 * sizeof(T)), kColorType[img.channels],
               PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
  png_write_info(png, info);
  // 16-bit samples are big-endian in a PNG; ours are in host order.
  if (sizeof(T) == 2 && std::endian::native == std::endian::little) png_set_swap(png);
  png_write_image(png, rows.data());
  png_write_end(png, nullptr);
  png_destroy_write_struct(&png, &info);
  return "";
}

// The whole PNG file in memory, so it can be written atomically.
template <class T>
std::vector<uint8_t> encode_png(const std::string& path, const Image<T>& img) {
  if (img.empty() || img.channels < 1 || img.channels > 4 ||
      img.data.size() != size_t(img.width) * size_t(img.height) * size_t(img.channels))
    throw_error(path, "", "cannot write an empty image, one with other than 1-4 channels or an inconsistent one");
  std::vector<uint8_t> out;
  const std::string error = png_encode(img, &out);
  if (!error.empty()) throw_error(path, "", "cannot write PNG: " + error);
  return out;
}

// The last two bytes of a file (fewer if it is shorter).
std::vector<uint8_t> file_tail(const std::string& path) {
  std::ifstream in(path, std::ios::binary | std::ios::ate);
  const std::streamoff size = in ? std::streamoff(in.tellg()) : 0;
  std::vector<uint8_t> tail(size_t(std::min<std::streamoff>(size, 2)));
  if (tail.empty()) return tail;
  in.seekg(size - std::streamoff(tail.size()));
  in.read(reinterpret_cast<char*>(tail.data()), std::streamsize(tail.size()));
  if (!in) tail.clear();
  return tail;
}

}  // namespace

ImageInfo probe_png_jpeg(const std::string& path, const ImageLimits& limits) {
  ImageInfo info;
  std::vector<uint8_t> head = read_file_prefix(path, 8);
  info.format = sniff_bytes(head.data(), head.size());
  std::vector<uint8_t> bytes = read_file_bytes(path);
  stb::Info si = stb::info_from_memory(bytes.data(), bytes.size());
  check_png_header_size(path, bytes, limits);
  if (!si.ok) stb_failure(path, "header");
  check_size(path, si.width, si.height, limits);
  info.width = si.width;
  info.height = si.height;
  info.channels = si.channels;
  info.bits = si.is_16_bit ? 16 : 8;
  return info;
}

ImageF read_png_jpeg(const std::string& path, const ImageLimits& limits) {
  return decode_float(path, read_file_bytes(path), limits);
}

}  // namespace image_detail

using namespace image_detail;

ImageU8 read_image_u8(const std::string& path, const ImageLimits& limits) {
  std::vector<uint8_t> bytes = read_file_bytes(path);
  return decode_stb<uint8_t>(path, bytes, limits);
}

ImageU16 read_image_u16(const std::string& path, const ImageLimits& limits) {
  std::vector<uint8_t> bytes = read_file_bytes(path);
  return decode_stb<uint16_t>(path, bytes, limits);
}

std::vector<uint8_t> encode_png_bytes(const ImageU8& img, const std::string& name) { return encode_png(name, img); }

ImageU8 decode_image_u8(const std::vector<uint8_t>& bytes, const std::string& name, const ImageLimits& limits) {
  return decode_stb<uint8_t>(name, bytes, limits);
}

void write_png(const std::string& path, const ImageU8& img) {
  const std::vector<uint8_t> bytes = encode_png(path, img);
  write_file_atomic(path, bytes.data(), bytes.size());
}

void write_png(const std::string& path, const ImageU16& img) {
  const std::vector<uint8_t> bytes = encode_png(path, img);
  write_file_atomic(path, bytes.data(), bytes.size());
}

void write_jpeg(const std::string& path, const ImageU8& img, int quality) {
  if (img.empty() || img.channels < 1 || img.channels > 4) throw_error(path, "", "cannot write an empty image or one with other than 1-4 channels");
  ensure_parent_dir(path);
  // stb writes the file itself and ignores write errors: write a temporary, check that it ends
  // with the end-of-image marker (a full disk cuts it short), then commit it.
  const std::string tmp = temp_path_for(path);
  if (!stb::write_jpeg(tmp.c_str(), img.width, img.height, img.channels, img.data.data(), quality)) {
    const std::string why = std::strerror(errno);
    std::remove(tmp.c_str());
    throw_error(path, "", "cannot write JPEG: " + why);
  }
  const std::vector<uint8_t> tail = file_tail(tmp);
  if (tail.size() != 2 || tail[0] != 0xFF || tail[1] != 0xD9) {
    std::remove(tmp.c_str());
    throw_error(path, "", "write failed: the JPEG was cut short (disk full?)");
  }
  commit_temp_file(tmp, path);
}

}  // namespace pleno
