// The EXR header walked before OpenEXR reads it (see the comment below).
#include <ImfVersion.h>

#include <cstdio>
#include <cstring>
#include <fstream>

#include "core/image/image_io_internal.h"
#include "core/util/error.h"
#include "core/util/file_util.h"
#include "core/util/log.h"

namespace pleno::image_detail {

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

}  // namespace

// Multi-part and deep files are refused from the version field.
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

}  // namespace pleno::image_detail
