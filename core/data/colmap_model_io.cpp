#include "core/data/colmap_model_io.h"

#include <algorithm>
#include <array>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <sstream>

#include "core/util/error.h"
#include "core/util/file_util.h"
#include "core/util/log.h"

namespace fs = std::filesystem;

namespace pleno {
namespace {

struct Reader {
  const std::string& path;
  const std::vector<uint8_t>& bytes;
  size_t pos = 0;
  template <class T>
  T get(const std::string& field) {
    if (bytes.size() - pos < sizeof(T))
      throw_error(path, field, strprintf("file ends after %zu bytes (truncated)", bytes.size()));
    T v;
    std::memcpy(&v, bytes.data() + pos, sizeof(T));
    pos += sizeof(T);
    return v;
  }
  size_t remaining() const { return bytes.size() - pos; }
};

struct Writer {
  std::string out;
  template <class T>
  void put(T v) {
    out.append(reinterpret_cast<const char*>(&v), sizeof(T));
  }
};

double parse_number(const std::string& path, const std::string& field, const std::string& s) {
  char* end = nullptr;
  errno = 0;
  const double v = std::strtod(s.c_str(), &end);
  if (s.empty() || *end != '\0' || errno == ERANGE || !std::isfinite(v))
    throw_error(path, field, "expected a finite number, got \"" + s + "\"");
  return v;
}

uint64_t parse_unsigned(const std::string& path, const std::string& field, const std::string& s) {
  char* end = nullptr;
  errno = 0;
  if (s.empty() || s[0] == '-') throw_error(path, field, "expected a non-negative integer, got \"" + s + "\"");
  const unsigned long long v = std::strtoull(s.c_str(), &end, 10);
  if (*end != '\0' || errno == ERANGE) throw_error(path, field, "expected a non-negative integer, got \"" + s + "\"");
  return v;
}

std::string g17(double v) { return strprintf("%.17g", v); }

}  // namespace

std::vector<ColmapPoint> read_colmap_points_text(const std::string& path) {
  const std::string text = read_file_text(path);
  std::vector<ColmapPoint> pts;
  std::istringstream in(text);
  std::string line;
  size_t ln = 0;
  while (std::getline(in, line)) {
    ++ln;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    size_t first = line.find_first_not_of(" \t");
    if (first == std::string::npos || line[first] == '#') continue;
    std::istringstream ls(line);
    std::vector<std::string> t;
    for (std::string s; ls >> s;) t.push_back(s);
    const std::string where = strprintf("line %zu", ln);
    if (t.size() < 8) throw_error(path, where, "expected POINT3D_ID X Y Z R G B ERROR TRACK[]");
    if ((t.size() - 8) % 2 != 0)
      throw_error(path, where, "expected the track as pairs IMAGE_ID POINT2D_IDX (odd number of values)");
    ColmapPoint p;
    p.id = parse_unsigned(path, where + " point id", t[0]);
    for (int i = 0; i < 3; ++i) p.xyz[i] = parse_number(path, where + " xyz", t[size_t(1 + i)]);
    for (int i = 0; i < 3; ++i) {
      const uint64_t c = parse_unsigned(path, where + " colour", t[size_t(4 + i)]);
      if (c > 255) throw_error(path, where + " colour", "expected 0..255, got " + t[size_t(4 + i)]);
      p.rgb[i] = uint8_t(c);
    }
    p.error = parse_number(path, where + " error", t[7]);
    p.track_length = uint32_t((t.size() - 8) / 2);
    pts.push_back(p);
  }
  return pts;
}

std::vector<ColmapPoint> read_colmap_points_binary(const std::string& path) {
  const std::vector<uint8_t> bytes = read_file_bytes(path);
  Reader r{path, bytes};
  const uint64_t n = r.get<uint64_t>("point count");
  constexpr uint64_t kMinRecord = 8 + 24 + 3 + 8 + 8;
  if (n > r.remaining() / kMinRecord)
    throw_error(path, "point count",
                strprintf("declares %llu points but only %zu bytes follow (truncated)", (unsigned long long)n,
                          r.remaining()));
  std::vector<ColmapPoint> pts;
  pts.reserve(size_t(n));
  for (uint64_t k = 0; k < n; ++k) {
    const std::string field = strprintf("point record %llu", (unsigned long long)k);
    ColmapPoint p;
    p.id = r.get<uint64_t>(field + " id");
    for (int i = 0; i < 3; ++i) p.xyz[i] = r.get<double>(field + " xyz");
    if (!p.xyz.allFinite()) throw_error(path, field, "expected finite coordinates");
    for (int i = 0; i < 3; ++i) p.rgb[i] = r.get<uint8_t>(field + " colour");
    p.error = r.get<double>(field + " error");
    const uint64_t track = r.get<uint64_t>(field + " track length");
    if (track > r.remaining() / 8)
      throw_error(path, field,
                  strprintf("declares a track of %llu observations but only %zu bytes follow (truncated)",
                            (unsigned long long)track, r.remaining()));
    r.pos += size_t(track) * 8;
    p.track_length = uint32_t(track);
    pts.push_back(p);
  }
  if (r.remaining() != 0) throw_error(path, "", strprintf("%zu unexpected bytes after the last point", r.remaining()));
  return pts;
}

std::vector<ColmapPoint> read_colmap_points(const std::string& model_dir) {
  std::error_code ec;
  const fs::path bin = fs::path(model_dir) / "points3D.bin", txt = fs::path(model_dir) / "points3D.txt";
  if (fs::is_regular_file(bin, ec)) return read_colmap_points_binary(bin.string());
  if (fs::is_regular_file(txt, ec)) return read_colmap_points_text(txt.string());
  return {};
}

void write_colmap_model_text(const std::string& dir, const ColmapSparseModel& model,
                             const std::vector<ColmapPoint>& points) {
  fs::create_directories(dir);
  std::string cams = "# Camera list with one line of data per camera:\n#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n";
  cams += strprintf("# Number of cameras: %zu\n", model.cameras.size());
  for (const auto& [id, c] : model.cameras) {
    cams += strprintf("%u %s %d %d", id, colmap_model_name(c.model), c.width, c.height);
    for (double p : c.params) cams += " " + g17(p);
    cams += "\n";
  }
  std::string ims = "# Image list with two lines of data per image:\n";
  ims += "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n#   POINTS2D[] as (X, Y, POINT3D_ID)\n";
  ims += strprintf("# Number of images: %zu, mean observations per image: 0\n", model.images.size());
  for (const ColmapImage& im : model.images) {
    ims += std::to_string(im.id);
    for (int i = 0; i < 4; ++i) ims += " " + g17(im.qvec[i]);
    for (int i = 0; i < 3; ++i) ims += " " + g17(im.tvec[i]);
    ims += " " + std::to_string(im.camera_id) + " " + im.name + "\n\n";
  }
  std::string pts = "# 3D point list with one line of data per point:\n";
  pts += "#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)\n";
  pts += strprintf("# Number of points: %zu, mean track length: 0\n", points.size());
  for (const ColmapPoint& p : points) {
    pts += strprintf("%llu %s %s %s %d %d %d %s", (unsigned long long)p.id, g17(p.xyz.x()).c_str(),
                     g17(p.xyz.y()).c_str(), g17(p.xyz.z()).c_str(), p.rgb[0], p.rgb[1], p.rgb[2],
                     g17(p.error).c_str());
    for (uint32_t k = 0; k < p.track_length; ++k) pts += " 0 0";
    pts += "\n";
  }
  write_file_atomic((fs::path(dir) / "cameras.txt").string(), cams);
  write_file_atomic((fs::path(dir) / "images.txt").string(), ims);
  write_file_atomic((fs::path(dir) / "points3D.txt").string(), pts);
}

void write_colmap_model_binary(const std::string& dir, const ColmapSparseModel& model,
                               const std::vector<ColmapPoint>& points) {
  fs::create_directories(dir);
  Writer c;
  c.put<uint64_t>(model.cameras.size());
  for (const auto& [id, cam] : model.cameras) {
    c.put<uint32_t>(id);
    c.put<int32_t>(int32_t(cam.model));
    c.put<uint64_t>(uint64_t(cam.width));
    c.put<uint64_t>(uint64_t(cam.height));
    for (double p : cam.params) c.put<double>(p);
  }
  Writer im;
  im.put<uint64_t>(model.images.size());
  for (const ColmapImage& i : model.images) {
    im.put<uint32_t>(i.id);
    for (int k = 0; k < 4; ++k) im.put<double>(i.qvec[k]);
    for (int k = 0; k < 3; ++k) im.put<double>(i.tvec[k]);
    im.put<uint32_t>(i.camera_id);
    im.out += i.name;
    im.out.push_back('\0');
    im.put<uint64_t>(0);
  }
  Writer pt;
  pt.put<uint64_t>(points.size());
  for (const ColmapPoint& p : points) {
    pt.put<uint64_t>(p.id);
    for (int k = 0; k < 3; ++k) pt.put<double>(p.xyz[k]);
    for (int k = 0; k < 3; ++k) pt.put<uint8_t>(p.rgb[k]);
    pt.put<double>(p.error);
    pt.put<uint64_t>(p.track_length);
    for (uint32_t k = 0; k < p.track_length; ++k) {
      pt.put<uint32_t>(0);
      pt.put<uint32_t>(0);
    }
  }
  write_file_atomic((fs::path(dir) / "cameras.bin").string(), c.out);
  write_file_atomic((fs::path(dir) / "images.bin").string(), im.out);
  write_file_atomic((fs::path(dir) / "points3D.bin").string(), pt.out);
}

void write_point_cloud_ply(const std::string& path, const std::vector<Eigen::Vector3d>& xyz,
                           const std::vector<std::array<uint8_t, 3>>& rgb) {
  if (rgb.size() != xyz.size()) throw_error(path, "", "point and colour counts differ");
  Writer w;
  w.out = strprintf(
      "ply\nformat binary_little_endian 1.0\ncomment written by pleno import\nelement vertex %zu\n"
      "property float x\nproperty float y\nproperty float z\n"
      "property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n",
      xyz.size());
  for (size_t i = 0; i < xyz.size(); ++i) {
    for (int k = 0; k < 3; ++k) w.put<float>(float(xyz[i][k]));
    for (int k = 0; k < 3; ++k) w.put<uint8_t>(rgb[i][size_t(k)]);
  }
  ensure_parent_dir(path);
  write_file_atomic(path, w.out);
}

namespace {
// Bytes of a PLY scalar type (0 when unknown).
int ply_type_size(const std::string& t) {
  if (t == "char" || t == "uchar" || t == "int8" || t == "uint8") return 1;
  if (t == "short" || t == "ushort" || t == "int16" || t == "uint16") return 2;
  if (t == "int" || t == "uint" || t == "float" || t == "int32" || t == "uint32" || t == "float32") return 4;
  if (t == "double" || t == "float64") return 8;
  return 0;
}
}  // namespace

void read_point_cloud_ply(const std::string& path, std::vector<Eigen::Vector3d>* xyz,
                          std::vector<std::array<uint8_t, 3>>* rgb) {
  xyz->clear();
  rgb->clear();
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) throw_error(path, "", "no such point cloud file");
  const std::string data = read_file_text(path);
  if (data.compare(0, 3, "ply") != 0) throw_error(path, "", "not a PLY file (expected \"ply\" first)");
  const size_t end = data.find("end_header");
  if (end == std::string::npos) throw_error(path, "", "PLY header without end_header");
  size_t body = data.find('\n', end);
  if (body == std::string::npos) throw_error(path, "", "PLY header without end_header");
  ++body;
  std::istringstream header(data.substr(0, end));
  std::string line, format;
  long long count = -1;
  bool in_vertex = false, first_element = true;
  struct Prop {
    std::string name, type;
    int size;
  };
  std::vector<Prop> props;
  while (std::getline(header, line)) {
    std::istringstream ls(line);
    std::string word;
    ls >> word;
    if (word == "format") {
      ls >> format;
    } else if (word == "element") {
      std::string name;
      ls >> name;
      if (first_element) {
        if (name != "vertex") throw_error(path, "header", "expected the vertex element first, got " + name);
        if (!(ls >> count) || count < 0) throw_error(path, "header", "bad vertex count");
        in_vertex = true;
      } else {
        in_vertex = false;
      }
      first_element = false;
    } else if (word == "property" && in_vertex) {
      std::string type, name;
      ls >> type >> name;
      if (type == "list") throw_error(path, "header", "list properties on vertices are not supported");
      const int size = ply_type_size(type);
      if (size == 0) throw_error(path, "header", "unknown property type " + type);
      props.push_back({name, type, size});
    }
  }
  if (count < 0) throw_error(path, "header", "no vertex element");
  if (format != "binary_little_endian" && format != "ascii")
    throw_error(path, "header", "unsupported PLY format \"" + format + "\" (binary_little_endian or ascii)");
  int ix[3] = {-1, -1, -1}, ic[3] = {-1, -1, -1};
  const char* xyz_names[3] = {"x", "y", "z"};
  const char* rgb_names[3] = {"red", "green", "blue"};
  size_t stride = 0;
  std::vector<size_t> offset;
  for (size_t i = 0; i < props.size(); ++i) {
    offset.push_back(stride);
    stride += size_t(props[i].size);
    for (int k = 0; k < 3; ++k) {
      if (props[i].name == xyz_names[k]) ix[k] = int(i);
      if (props[i].name == rgb_names[k]) ic[k] = int(i);
    }
  }
  for (int k = 0; k < 3; ++k)
    if (ix[k] < 0) throw_error(path, "header", std::string("vertices without the ") + xyz_names[k] + " property");
  const bool colours = ic[0] >= 0 && ic[1] >= 0 && ic[2] >= 0;
  for (int k = 0; k < 3 && colours; ++k)
    if (props[size_t(ic[k])].type != "uchar" && props[size_t(ic[k])].type != "uint8")
      throw_error(path, "header", "expected uchar colours");
  for (int k = 0; k < 3; ++k)
    if (props[size_t(ix[k])].size < 4 || props[size_t(ix[k])].type.find("int") != std::string::npos)
      throw_error(path, "header", "expected float or double coordinates");
  const size_t n = size_t(count);
  if (format == "binary_little_endian") {
    if (stride == 0 || (data.size() - body) / stride < n)
      throw_error(path, "", strprintf("truncated: the header promises %zu vertices", n));
    xyz->reserve(n);
    rgb->reserve(n);
    for (size_t v = 0; v < n; ++v) {
      const char* rec = data.data() + body + v * stride;
      Eigen::Vector3d p;
      for (int k = 0; k < 3; ++k) {
        const Prop& pr = props[size_t(ix[k])];
        if (pr.size == 4) {
          float f;
          std::memcpy(&f, rec + offset[size_t(ix[k])], 4);
          p[k] = f;
        } else {
          std::memcpy(&p[k], rec + offset[size_t(ix[k])], 8);
        }
      }
      if (!p.allFinite()) throw_error(path, strprintf("vertex %zu", v), "non-finite coordinates");
      std::array<uint8_t, 3> c = {255, 255, 255};
      if (colours)
        for (int k = 0; k < 3; ++k) c[size_t(k)] = uint8_t(rec[offset[size_t(ic[k])]]);
      xyz->push_back(p);
      rgb->push_back(c);
    }
  } else {
    std::istringstream in(data.substr(body));
    for (size_t v = 0; v < n; ++v) {
      std::vector<double> vals(props.size());
      for (double& x : vals)
        if (!(in >> x)) throw_error(path, strprintf("vertex %zu", v), strprintf("truncated: the header promises %zu vertices", n));
      const Eigen::Vector3d p(vals[size_t(ix[0])], vals[size_t(ix[1])], vals[size_t(ix[2])]);
      if (!p.allFinite()) throw_error(path, strprintf("vertex %zu", v), "non-finite coordinates");
      std::array<uint8_t, 3> c = {255, 255, 255};
      if (colours)
        for (int k = 0; k < 3; ++k) c[size_t(k)] = uint8_t(std::clamp(vals[size_t(ic[k])], 0.0, 255.0));
      xyz->push_back(p);
      rgb->push_back(c);
    }
  }
}

}  // namespace pleno
