#include "core/image/image_io.h"

#include <ImfChannelList.h>
#include <ImfFrameBuffer.h>
#include <ImfHeader.h>
#include <ImfInputFile.h>
#include <ImfOutputFile.h>
#include <ImfVersion.h>
#include <Imath/half.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <memory>
#include <mutex>

#include "core/util/crc32.h"
#include "core/util/error.h"
#include "core/util/file_util.h"
#include "core/util/log.h"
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

// Big-endian samples of one row (8- or 16-bit) for the PNG encoder.
template <class T>
void png_row_bytes(const Image<T>& img, int y, uint8_t* out) {
  const T* src = img.pixel(0, y);
  const size_t n = size_t(img.width) * size_t(img.channels);
  for (size_t i = 0; i < n; ++i) {
    if constexpr (sizeof(T) == 1) {
      out[i] = src[i];
    } else {
      out[2 * i] = uint8_t(src[i] >> 8);
      out[2 * i + 1] = uint8_t(src[i] & 0xFF);
    }
  }
}

uint8_t paeth(int a, int b, int c) {
  const int p = a + b - c, pa = std::abs(p - a), pb = std::abs(p - b), pc = std::abs(p - c);
  return uint8_t(pa <= pb && pa <= pc ? a : pb <= pc ? b : c);
}

// Filtered scanlines (filter byte + row) ready for zlib. Each row takes the PNG filter whose
// output has the smallest sum of absolute signed bytes (the heuristic the PNG spec suggests).
template <class T>
std::vector<uint8_t> png_filtered_rows(const Image<T>& img) {
  const size_t bpp = size_t(img.channels) * sizeof(T);
  const size_t row = size_t(img.width) * bpp;
  std::vector<uint8_t> prev(row, 0), cur(row), trial(row), best(row);
  std::vector<uint8_t> out;
  out.reserve((row + 1) * size_t(img.height));
  for (int y = 0; y < img.height; ++y) {
    png_row_bytes(img, y, cur.data());
    uint64_t best_cost = UINT64_MAX;
    uint8_t best_filter = 0;
    for (uint8_t f = 0; f < 5; ++f) {
      uint64_t cost = 0;
      for (size_t i = 0; i < row; ++i) {
        const int a = i >= bpp ? cur[i - bpp] : 0, b = prev[i], c = i >= bpp ? prev[i - bpp] : 0;
        const int pred = f == 0 ? 0 : f == 1 ? a : f == 2 ? b : f == 3 ? (a + b) / 2 : paeth(a, b, c);
        trial[i] = uint8_t(cur[i] - pred);
        cost += uint64_t(std::abs(int(int8_t(trial[i]))));
      }
      if (cost < best_cost) {
        best_cost = cost;
        best_filter = f;
        best.swap(trial);
      }
    }
    out.push_back(best_filter);
    out.insert(out.end(), best.begin(), best.end());
    prev.swap(cur);
  }
  return out;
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

// Chooses which channels of an EXR to read from the header's channel names (throws to refuse).
using ExrChannelChooser = std::function<std::vector<std::string>(const std::vector<std::string>& names)>;
ExrImage read_exr_channels(const std::string& path, const ImageLimits& limits, const ExrChannelChooser& choose);

struct StbDeleter {
  void operator()(void* p) const { stb::free_pixels(p); }
};

// Decodes PNG/JPEG bytes with the header checked first. Returns 8- or 16-bit samples.
template <class T>
Image<T> decode_stb(const std::string& path, const std::vector<uint8_t>& bytes, const ImageLimits& limits) {
  ImageFormat f = sniff_bytes(bytes.data(), bytes.size());
  if (f == ImageFormat::kExr) throw_error(path, "", "is an EXR file; expected PNG or JPEG here");
  if (f == ImageFormat::kUnknown)
    throw_error(path, "", bytes.empty() ? "empty file: not a PNG, JPEG or EXR image"
                                        : "not a PNG, JPEG or EXR file (unrecognised signature)");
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

void put_u32_be(std::vector<uint8_t>& out, uint32_t v) {
  out.push_back(uint8_t(v >> 24));
  out.push_back(uint8_t(v >> 16));
  out.push_back(uint8_t(v >> 8));
  out.push_back(uint8_t(v));
}

void png_chunk(std::vector<uint8_t>& out, const char type[4], const uint8_t* data, size_t n) {
  put_u32_be(out, static_cast<uint32_t>(n));
  size_t start = out.size();
  out.insert(out.end(), type, type + 4);
  out.insert(out.end(), data, data + n);
  put_u32_be(out, crc32(out.data() + start, n + 4));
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

namespace {

// ---- EXR header pre-check ----
// OpenEXR allocates an attribute's declared size (an int32 from the file) before reading its
// value, and a string vector's or preview's inner sizes likewise, so a few hundred corrupt bytes
// can ask for gigabytes. The header (after magic and version: attributes as name\0 type\0 int32
// size, value, up to an empty name) is walked here first, with every size checked against the
// bytes left in the file, the values OpenEXR reads regardless of the declared size checked to
// have that size (so both walks stay in step), and the data window checked against the limits.

// Every refusal says "cannot read EXR", as do OpenEXR's own errors below.
[[noreturn]] void exr_error(const std::string& path, const std::string& field, const std::string& what) {
  throw_error(path, field, "cannot read EXR: " + what);
}

// Value sizes of the attribute types OpenEXR reads field by field whatever size is declared.
struct ExrFixedType {
  const char* name;
  int32_t size;
};
constexpr ExrFixedType kExrFixedTypes[] = {
    {"box2i", 16},    {"box2f", 16},    {"chromaticities", 32}, {"compression", 1}, {"double", 8},
    {"envmap", 1},    {"float", 4},     {"int", 4},             {"keycode", 28},    {"lineOrder", 1},
    {"m33f", 36},     {"m33d", 72},     {"m44f", 64},           {"m44d", 128},      {"rational", 8},
    {"tiledesc", 9},  {"timecode", 8},  {"v2i", 8},             {"v2f", 8},         {"v2d", 16},
    {"v3i", 12},      {"v3f", 12},      {"v3d", 24},            {"deepImageState", 1},
};

// A header name or type for a message: printable ASCII kept, other bytes as \xNN.
std::string printable(const std::string& s) {
  std::string out;
  for (char ch : s) {
    const auto u = static_cast<unsigned char>(ch);
    if (u >= 0x20 && u < 0x7f && u != '"') out += ch;
    else out += strprintf("\\x%02x", u);
  }
  return out;
}

int32_t load_i32_le(const uint8_t* p) {
  return int32_t(uint32_t(p[0]) | uint32_t(p[1]) << 8 | uint32_t(p[2]) << 16 | uint32_t(p[3]) << 24);
}

class ExrHeaderWalker {
 public:
  explicit ExrHeaderWalker(const std::string& path) : m_path(path), m_in(path, std::ios::binary) {
    if (!m_in) exr_error(path, "", "cannot open file");
    m_in.seekg(0, std::ios::end);
    const std::streamoff end = m_in.tellg();
    if (end < 0) exr_error(path, "", "cannot read file size");
    m_size = uint64_t(end);
    m_in.seekg(0);
  }
  uint64_t left() const { return m_size - m_pos; }
  void read(void* out, uint64_t n, const std::string& field, const char* what) {
    if (n > left())
      exr_error(m_path, field,
                  strprintf("truncated: the file ends inside %s (offset %llu, %llu bytes needed, %llu left)", what,
                            (unsigned long long)m_pos, (unsigned long long)n, (unsigned long long)left()));
    m_in.read(static_cast<char*>(out), std::streamsize(n));
    if (!m_in) exr_error(m_path, field, "read error");
    m_pos += n;
  }
  std::vector<uint8_t> bytes(uint64_t n, const std::string& field, const char* what) {
    std::vector<uint8_t> v(static_cast<size_t>(std::min<uint64_t>(n, left())));
    read(v.data(), n, field, what);
    return v;
  }
  void skip(uint64_t n, const std::string& field, const char* what) {
    if (n > left()) read(nullptr, n, field, what);  // throws
    m_in.seekg(std::streamoff(n), std::ios::cur);
    m_pos += n;
  }
  // A NUL-terminated name of at most max_len characters.
  std::string name(size_t max_len, const std::string& field, const char* what) {
    std::string s;
    for (;;) {
      char ch = 0;
      read(&ch, 1, field, what);
      if (ch == 0) return s;
      s += ch;
      if (s.size() > max_len)
        exr_error(m_path, field,
                    strprintf("%s \"%s...\" is longer than %zu characters; expected a NUL-terminated name", what,
                              printable(s).c_str(), max_len));
    }
  }

 private:
  const std::string& m_path;
  std::ifstream m_in;
  uint64_t m_size = 0, m_pos = 0;
};

// chlist: per channel name\0, int32 pixel type, u8 pLinear, 3 reserved, int32 x/y sampling; an
// empty name ends it, at exactly the declared size.
void check_exr_chlist(const std::string& path, const std::string& field, const std::vector<uint8_t>& v) {
  size_t pos = 0;
  for (;;) {
    const void* nul = pos < v.size() ? std::memchr(v.data() + pos, 0, v.size() - pos) : nullptr;
    if (!nul) exr_error(path, field, "channel list ends inside a channel name; expected name\\0 and 16 bytes per channel, then \\0");
    const size_t n = size_t(static_cast<const uint8_t*>(nul) - (v.data() + pos));
    if (n > 255) exr_error(path, field, "channel name longer than 255 characters");
    pos += n + 1;
    if (n == 0) break;
    if (v.size() - pos < 16)
      exr_error(path, field, "channel list ends inside a channel description; expected 16 bytes after each name");
    pos += 16;
  }
  if (pos != v.size())
    exr_error(path, field,
                strprintf("channel list takes %zu bytes but the attribute declares %zu; expected them to match", pos,
                          v.size()));
}

// stringvector: int32 length + characters, repeated to the declared size.
void check_exr_stringvector(const std::string& path, const std::string& field, const std::vector<uint8_t>& v) {
  size_t pos = 0;
  while (pos < v.size()) {
    if (v.size() - pos < 4) exr_error(path, field, "string vector ends inside a string length");
    const int32_t n = load_i32_le(&v[pos]);
    pos += 4;
    if (n < 0 || uint64_t(n) > v.size() - pos)
      exr_error(path, field,
                  strprintf("string of %d bytes in a string vector with %zu bytes left; expected 0 to %zu", int(n),
                            v.size() - pos, v.size() - pos));
    pos += size_t(n);
  }
}

// Every attribute within the file, sizes consistent with their types, the image within limits
// and its offset table within the file. Multi-part and deep files are refused from the version
// field. Throws pleno::Error naming the file and the attribute.
void check_exr_header(const std::string& path, const ImageLimits& limits) {
  const std::vector<uint8_t> head = read_file_prefix(path, 8);
  if (head.size() < 8 || sniff_bytes(head.data(), head.size()) != ImageFormat::kExr)
    throw_error(path, "", "not an OpenEXR file (bad magic number)");
  const int version = load_i32_le(head.data() + 4);
  if (Imf::isMultiPart(version))
    throw_error(path, "", "multi-part EXR files are not supported; expected a single-part image");
  if (Imf::isNonImage(version)) throw_error(path, "", "deep EXR files are not supported; expected a flat image");
  if (Imf::getVersion(version) != 2 || !Imf::supportsFlags(Imf::getFlags(version)))
    exr_error(path, "version",
              strprintf("version %d with flags 0x%x; expected version 2 with known flags", Imf::getVersion(version),
                        unsigned(Imf::getFlags(version))));
  ExrHeaderWalker r(path);
  r.skip(8, "", "the magic number and version");
  const size_t max_name = (version & Imf::LONG_NAMES_FLAG) ? 255 : 31;
  bool have_window = false, have_tiles = false;
  int32_t window[4] = {0, 0, 0, 0};
  uint32_t tile[2] = {0, 0};
  int compression = -1;
  for (int count = 0;; ++count) {
    const std::string at = strprintf("header attribute %d", count);
    const std::string name = r.name(max_name, at, "an attribute name");
    if (name.empty()) break;
    const std::string field = "header attribute \"" + printable(name) + "\"";
    const std::string type = r.name(max_name, field, "an attribute type name");
    if (type.empty()) exr_error(path, field, "empty type name; expected an attribute type such as box2i or chlist");
    uint8_t sz[4];
    r.read(sz, 4, field, "an attribute size");
    const int32_t size = load_i32_le(sz);
    if (size < 0 || uint64_t(size) > r.left())
      exr_error(path, field,
                  strprintf("truncated or corrupt: type %s declares %d bytes but %llu are left in the file; expected a size within the file",
                            printable(type).c_str(), int(size), (unsigned long long)r.left()));
    for (const ExrFixedType& t : kExrFixedTypes)
      if (type == t.name && size != t.size)
        exr_error(path, field,
                    strprintf("type %s declares %d bytes; expected %d", t.name, int(size), int(t.size)));
    if (type == "chlist") {
      check_exr_chlist(path, field, r.bytes(uint64_t(size), field, "a channel list"));
    } else if (type == "stringvector") {
      check_exr_stringvector(path, field, r.bytes(uint64_t(size), field, "a string vector"));
    } else if (type == "preview") {
      if (size < 8) exr_error(path, field, strprintf("preview of %d bytes; expected at least 8 (width, height)", int(size)));
      uint8_t wh[8];
      r.read(wh, 8, field, "a preview size");
      const uint64_t pw = uint32_t(load_i32_le(wh)), ph = uint32_t(load_i32_le(wh + 4));
      if (pw * ph * 4 != uint64_t(size) - 8)
        exr_error(path, field,
                    strprintf("preview of %llux%llu pixels needs %llu bytes but the attribute holds %d; expected them to match",
                              (unsigned long long)pw, (unsigned long long)ph, (unsigned long long)(pw * ph * 4),
                              int(size) - 8));
      r.skip(uint64_t(size) - 8, field, "a preview");
    } else if (name == "dataWindow" && type == "box2i") {
      const std::vector<uint8_t> v = r.bytes(16, field, "the data window");
      for (int i = 0; i < 4; ++i) window[i] = load_i32_le(&v[size_t(4 * i)]);
      have_window = true;
    } else if (name == "tiles" && type == "tiledesc") {
      const std::vector<uint8_t> v = r.bytes(9, field, "the tile description");
      tile[0] = uint32_t(load_i32_le(&v[0]));
      tile[1] = uint32_t(load_i32_le(&v[4]));
      have_tiles = true;
    } else if (name == "compression" && type == "compression") {
      uint8_t c = 0;
      r.read(&c, 1, field, "the compression");
      compression = c;
    } else {
      r.skip(uint64_t(size), field, "an attribute value");
    }
  }
  if (!have_window) exr_error(path, "dataWindow", "missing; expected a box2i dataWindow attribute in the header");
  const int64_t w = int64_t(window[2]) - window[0] + 1, h = int64_t(window[3]) - window[1] + 1;
  check_size(path, w, h, limits);
  // The offset table (one uint64 per chunk; level 0 alone for tiled files) follows the header.
  uint64_t chunks = 0;
  if (version & Imf::TILED_FLAG) {
    if (!have_tiles) exr_error(path, "tiles", "missing; expected a tiledesc attribute in a tiled file");
    if (tile[0] < 1 || tile[1] < 1 || tile[0] > uint32_t(limits.max_dimension) || tile[1] > uint32_t(limits.max_dimension))
      exr_error(path, "tiles",
                  strprintf("tile size %ux%u; expected 1 to %d pixels per side", tile[0], tile[1], limits.max_dimension));
    chunks = ((uint64_t(w) + tile[0] - 1) / tile[0]) * ((uint64_t(h) + tile[1] - 1) / tile[1]);
  } else {
    // Scan lines per chunk: none, RLE, ZIPS 1; ZIP, PXR24 16; PIZ, B44(A), DWAA 32; DWAB 256.
    static constexpr int kLines[] = {1, 1, 1, 16, 32, 16, 32, 32, 32, 256};
    const int lines = compression >= 0 && compression < 10 ? kLines[compression] : 256;
    chunks = (uint64_t(h) + uint64_t(lines) - 1) / uint64_t(lines);
  }
  if (chunks * 8 > r.left())
    exr_error(path, "offset table",
                strprintf("truncated: %llu chunks need %llu bytes of offsets but %llu bytes follow the header",
                          (unsigned long long)chunks, (unsigned long long)(chunks * 8), (unsigned long long)r.left()));
}

}  // namespace

ImageInfo probe_image(const std::string& path, const ImageLimits& limits) {
  ImageInfo info;
  std::vector<uint8_t> head = read_file_prefix(path, 8);
  info.format = sniff_bytes(head.data(), head.size());
  if (info.format == ImageFormat::kExr) {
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
  if (info.format == ImageFormat::kUnknown)
    throw_error(path, "", head.empty() ? "empty file: not a PNG, JPEG or EXR image"
                                       : "not a PNG, JPEG or EXR file (unrecognised signature)");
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
  std::vector<uint8_t> bytes = read_file_bytes(path);
  stb::Info si = stb::info_from_memory(bytes.data(), bytes.size());
  if (si.ok && si.is_16_bit) return to_float(decode_stb<uint16_t>(path, bytes, limits));
  return to_float(decode_stb<uint8_t>(path, bytes, limits));
}

namespace {

// The whole PNG file in memory, so it can be written atomically (stb's file writer ignores
// write errors: on a full disk it would leave a truncated file and report success).
template <class T>
std::vector<uint8_t> encode_png(const std::string& path, const Image<T>& img) {
  if (img.empty() || img.channels < 1 || img.channels > 4 ||
      img.data.size() != size_t(img.width) * size_t(img.height) * size_t(img.channels))
    throw_error(path, "", "cannot write an empty image, one with other than 1-4 channels or an inconsistent one");
  const std::vector<uint8_t> raw = png_filtered_rows(img);
  if (raw.size() > 0x7fffffff) throw_error(path, "size", "image too large for the PNG writer (over 2 GiB of scanlines)");
  int zlen = 0;
  std::unique_ptr<uint8_t, StbDeleter> z(stb::zlib_compress(raw.data(), static_cast<int>(raw.size()), &zlen));
  if (!z || zlen < 0) throw_error(path, "", "zlib compression failed");
  static const uint8_t kColorType[5] = {0, 0, 4, 2, 6};
  std::vector<uint8_t> ihdr;
  put_u32_be(ihdr, uint32_t(img.width));
  put_u32_be(ihdr, uint32_t(img.height));
  ihdr.push_back(uint8_t(8 * sizeof(T)));
  ihdr.push_back(kColorType[img.channels]);
  ihdr.push_back(0);  // deflate
  ihdr.push_back(0);  // adaptive filtering
  ihdr.push_back(0);  // no interlace
  std::vector<uint8_t> out(kPngMagic, kPngMagic + 8);
  png_chunk(out, "IHDR", ihdr.data(), ihdr.size());
  png_chunk(out, "IDAT", z.get(), static_cast<size_t>(zlen));
  png_chunk(out, "IEND", nullptr, 0);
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

namespace {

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
