#include "core/data/dataset_colmap.h"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <set>
#include <sstream>

#include "core/data/dataset_common.h"
#include "core/util/error.h"
#include "core/util/file_util.h"
#include "core/util/log.h"

namespace fs = std::filesystem;

namespace pleno {
namespace {

constexpr int kMaxDimension = 1 << 15;  // as ImageLimits::max_dimension
constexpr const char* kSupportedModels = "SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL, RADIAL, OPENCV or OPENCV_FISHEYE";

struct ModelInfo {
  ColmapModel model;
  const char* name;
  int params;
};
constexpr ModelInfo kModels[] = {
    {ColmapModel::kSimplePinhole, "SIMPLE_PINHOLE", 3},
    {ColmapModel::kPinhole, "PINHOLE", 4},
    {ColmapModel::kSimpleRadial, "SIMPLE_RADIAL", 4},
    {ColmapModel::kRadial, "RADIAL", 5},
    {ColmapModel::kOpenCV, "OPENCV", 8},
    {ColmapModel::kOpenCVFisheye, "OPENCV_FISHEYE", 8},
    {ColmapModel::kFullOpenCV, "FULL_OPENCV", 12},
    {ColmapModel::kFov, "FOV", 5},
    {ColmapModel::kSimpleRadialFisheye, "SIMPLE_RADIAL_FISHEYE", 4},
    {ColmapModel::kRadialFisheye, "RADIAL_FISHEYE", 5},
    {ColmapModel::kThinPrismFisheye, "THIN_PRISM_FISHEYE", 12},
};

void check_size(const std::string& path, const std::string& field, uint64_t w, uint64_t h) {
  if (w < 1 || h < 1 || w > uint64_t(kMaxDimension) || h > uint64_t(kMaxDimension))
    throw_error(path, field,
                strprintf("size %llux%llu; expected 1 to %d pixels per side", (unsigned long long)w,
                          (unsigned long long)h, kMaxDimension));
}

// ---- text ----

// COLMAP separates fields by whitespace: every character std::isspace accepts (" \t\n\v\f\r"),
// the same set istringstream splits on.
bool is_space(char c) { return std::isspace(static_cast<unsigned char>(c)) != 0; }

// A field of a line: where it starts and ends, so the rest of a line can be taken from a field on.
struct Field {
  size_t begin, end;
};

std::vector<Field> fields(const std::string& line) {
  std::vector<Field> out;
  size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && is_space(line[i])) ++i;
    if (i == line.size()) break;
    const size_t b = i;
    while (i < line.size() && !is_space(line[i])) ++i;
    out.push_back({b, i});
  }
  return out;
}

// Whitespace-separated tokens of a line.
std::vector<std::string> tokens(const std::string& line) {
  std::vector<std::string> out;
  for (const Field& f : fields(line)) out.push_back(line.substr(f.begin, f.end - f.begin));
  return out;
}

double parse_double(const std::string& path, const std::string& field, const std::string& s) {
  double v = 0;
  auto [ptr, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (ec != std::errc() || ptr != s.data() + s.size() || !std::isfinite(v))
    throw_error(path, field, "expected a finite number, got \"" + s + "\"");
  return v;
}

uint64_t parse_uint(const std::string& path, const std::string& field, const std::string& s) {
  uint64_t v = 0;
  auto [ptr, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (ec != std::errc() || ptr != s.data() + s.size())
    throw_error(path, field, "expected a non-negative integer, got \"" + s + "\"");
  return v;
}

uint32_t parse_id(const std::string& path, const std::string& field, const std::string& s) {
  const uint64_t v = parse_uint(path, field, s);
  if (v > 0xffffffffu) throw_error(path, field, "expected a 32-bit id, got " + s);
  return uint32_t(v);
}

std::vector<std::string> read_lines(const std::string& path) {
  const std::string text = read_file_text(path);
  std::vector<std::string> lines;
  size_t pos = 0;
  while (pos <= text.size()) {
    size_t nl = text.find('\n', pos);
    if (nl == std::string::npos) nl = text.size();
    std::string line = text.substr(pos, nl - pos);
    if (!line.empty() && line.back() == '\r') line.pop_back();
    lines.push_back(std::move(line));
    pos = nl + 1;
  }
  return lines;
}

bool is_blank_or_comment(const std::string& line) {
  const std::vector<Field> f = fields(line);
  return f.empty() || line[f[0].begin] == '#';
}

// COLMAP's text writer states the record count in a header comment ("# Number of cameras: 3",
// "# Number of images: 2, mean observations per image: 0"); -1 when the file has none.
int64_t declared_count(const std::vector<std::string>& lines, const std::string& what) {
  const std::string key = "# Number of " + what + ":";
  for (const std::string& line : lines) {
    if (!is_blank_or_comment(line)) break;
    const size_t at = line.find(key);
    if (at == std::string::npos) continue;
    size_t b = at + key.size();
    while (b < line.size() && is_space(line[b])) ++b;
    int64_t n = -1;
    const auto [ptr, ec] = std::from_chars(line.data() + b, line.data() + line.size(), n);
    return ec == std::errc() && ptr != line.data() + b ? n : -1;
  }
  return -1;
}

void check_declared_count(const std::string& path, const std::vector<std::string>& lines, const std::string& what,
                          size_t found) {
  const int64_t n = declared_count(lines, what);
  if (n >= 0 && uint64_t(n) != found)
    throw_error(path, "header",
                strprintf("declares %lld %s but lists %zu (truncated?); expected as many as the header says",
                          (long long)n, what.c_str(), found));
}

// ---- binary (COLMAP writes little-endian; so does every machine Pleno targets) ----

class ByteReader {
 public:
  ByteReader(std::string path, std::vector<uint8_t> bytes) : m_path(std::move(path)), m_bytes(std::move(bytes)) {}
  template <class T>
  T get(const std::string& what) {
    if (remaining() < sizeof(T))
      throw_error(m_path, what,
                  strprintf("file truncated: expected %zu more bytes at offset %zu, the file has %zu", sizeof(T), m_pos,
                            m_bytes.size()));
    T v;
    std::memcpy(&v, m_bytes.data() + m_pos, sizeof(T));
    m_pos += sizeof(T);
    return v;
  }
  std::string get_cstring(const std::string& what) {
    const void* end = remaining() ? std::memchr(m_bytes.data() + m_pos, 0, remaining()) : nullptr;
    if (!end) throw_error(m_path, what, "file truncated inside a name: expected a NUL-terminated string");
    const size_t n = size_t(static_cast<const uint8_t*>(end) - (m_bytes.data() + m_pos));
    std::string s(reinterpret_cast<const char*>(m_bytes.data() + m_pos), n);
    m_pos += n + 1;
    return s;
  }
  void skip(uint64_t n, const std::string& what) {
    if (remaining() < n)
      throw_error(m_path, what,
                  strprintf("file truncated: expected %llu more bytes at offset %zu, the file has %zu",
                            (unsigned long long)n, m_pos, m_bytes.size()));
    m_pos += size_t(n);
  }
  size_t remaining() const { return m_bytes.size() - m_pos; }
  const std::string& path() const { return m_path; }

 private:
  std::string m_path;
  std::vector<uint8_t> m_bytes;
  size_t m_pos = 0;
};

// A count read from the file, checked against the bytes left so a corrupt count cannot make us
// allocate or loop for long.
uint64_t checked_count(ByteReader& r, const std::string& what, uint64_t min_record_bytes) {
  const uint64_t n = r.get<uint64_t>(what);
  if (n > r.remaining() / min_record_bytes)
    throw_error(r.path(), what,
                strprintf("declares %llu records but only %zu bytes follow (truncated or corrupt)",
                          (unsigned long long)n, r.remaining()));
  return n;
}

std::string model_dir_file(const fs::path& dir, const char* stem) {
  std::error_code ec;
  const fs::path bin = dir / (std::string(stem) + ".bin");
  if (fs::is_regular_file(bin, ec)) return bin.string();
  return (dir / (std::string(stem) + ".txt")).string();
}

bool has_model(const fs::path& dir) {
  std::error_code ec;
  auto any = [&](const char* stem) {
    return fs::is_regular_file(dir / (std::string(stem) + ".bin"), ec) ||
           fs::is_regular_file(dir / (std::string(stem) + ".txt"), ec);
  };
  return any("cameras") && any("images");
}

struct Layout {
  fs::path model_dir, image_dir;
};

bool find_layout(const std::string& spec, Layout* out) {
  std::error_code ec;
  const fs::path d(spec);
  if (!fs::is_directory(d, ec)) return false;
  for (const fs::path& m : {d / "sparse" / "0", d / "sparse"}) {
    if (has_model(m)) {
      *out = {m, d / "images"};
      return true;
    }
  }
  if (has_model(d)) {
    const fs::path abs = fs::absolute(d, ec).lexically_normal();
    fs::path base = abs.filename().empty() ? abs.parent_path() : abs;
    for (int up = 0; up < 2; ++up) {
      base = base.parent_path();
      if (fs::is_directory(base / "images", ec)) {
        *out = {d, base / "images"};
        return true;
      }
    }
    *out = {d, fs::path()};
    return true;
  }
  return false;
}

}  // namespace

const char* colmap_model_name(ColmapModel m) {
  for (const ModelInfo& i : kModels)
    if (i.model == m) return i.name;
  return "UNKNOWN";
}

bool colmap_model_from_name(const std::string& name, ColmapModel* m) {
  for (const ModelInfo& i : kModels)
    if (name == i.name) {
      *m = i.model;
      return true;
    }
  return false;
}

int colmap_model_param_count(int model_id) {
  for (const ModelInfo& i : kModels)
    if (int(i.model) == model_id) return i.params;
  return -1;
}

std::map<uint32_t, ColmapCamera> read_colmap_cameras_text(const std::string& path) {
  std::map<uint32_t, ColmapCamera> cams;
  const std::vector<std::string> lines = read_lines(path);
  for (size_t ln = 0; ln < lines.size(); ++ln) {
    if (is_blank_or_comment(lines[ln])) continue;
    const std::string where = strprintf("line %zu", ln + 1);
    const std::vector<std::string> t = tokens(lines[ln]);
    if (t.size() < 4) throw_error(path, where, "expected CAMERA_ID MODEL WIDTH HEIGHT PARAMS[]");
    ColmapCamera c;
    c.id = parse_id(path, where + " camera id", t[0]);
    const std::string field = where + " (camera " + t[0] + ")";
    if (!colmap_model_from_name(t[1], &c.model))
      throw_error(path, field, "unknown camera model \"" + t[1] + "\"; expected " + kSupportedModels);
    const uint64_t w = parse_uint(path, field + " width", t[2]), h = parse_uint(path, field + " height", t[3]);
    check_size(path, field, w, h);
    c.width = int(w);
    c.height = int(h);
    const int n = colmap_model_param_count(int(c.model));
    if (int(t.size()) - 4 != n)
      throw_error(path, field,
                  strprintf("%s takes %d parameters, got %zu", colmap_model_name(c.model), n, t.size() - 4));
    for (int i = 0; i < n; ++i) c.params.push_back(parse_double(path, field, t[size_t(4 + i)]));
    if (!cams.emplace(c.id, c).second) throw_error(path, field, "duplicate camera id " + t[0]);
  }
  check_declared_count(path, lines, "cameras", cams.size());
  return cams;
}

std::map<uint32_t, ColmapCamera> read_colmap_cameras_binary(const std::string& path) {
  ByteReader r(path, read_file_bytes(path));
  std::map<uint32_t, ColmapCamera> cams;
  const uint64_t n = checked_count(r, "camera count", 24);
  for (uint64_t k = 0; k < n; ++k) {
    const std::string field = strprintf("camera record %llu", (unsigned long long)k);
    ColmapCamera c;
    c.id = r.get<uint32_t>(field + " id");
    const int model_id = r.get<int32_t>(field + " model id");
    const std::string named = strprintf("camera %u", c.id);
    const int np = colmap_model_param_count(model_id);
    if (np < 0)
      throw_error(path, named,
                  strprintf("unknown camera model id %d; expected %s (ids 0-5)", model_id, kSupportedModels));
    c.model = ColmapModel(model_id);
    const uint64_t w = r.get<uint64_t>(named + " width"), h = r.get<uint64_t>(named + " height");
    check_size(path, named, w, h);
    c.width = int(w);
    c.height = int(h);
    for (int i = 0; i < np; ++i) {
      const double v = r.get<double>(named + " params");
      if (!std::isfinite(v)) throw_error(path, named, "expected finite camera parameters");
      c.params.push_back(v);
    }
    if (!cams.emplace(c.id, c).second) throw_error(path, named, strprintf("duplicate camera id %u", c.id));
  }
  if (r.remaining() != 0) throw_error(path, "", strprintf("%zu unexpected bytes after the last camera", r.remaining()));
  return cams;
}

std::vector<ColmapImage> read_colmap_images_text(const std::string& path) {
  std::vector<ColmapImage> images;
  const std::vector<std::string> lines = read_lines(path);
  for (size_t ln = 0; ln < lines.size(); ++ln) {
    if (is_blank_or_comment(lines[ln])) continue;
    const std::string where = strprintf("line %zu", ln + 1);
    const std::string& line = lines[ln];
    const std::vector<Field> f = fields(line);
    if (f.size() < 10)
      throw_error(
          path, where,
          strprintf("expected IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME, got %zu fields (truncated?)", f.size()));
    auto t = [&](size_t i) { return line.substr(f[i].begin, f[i].end - f[i].begin); };
    ColmapImage im;
    im.id = parse_id(path, where + " image id", t(0));
    const std::string field = where + " (image " + t(0) + ")";
    for (int i = 0; i < 4; ++i) im.qvec[i] = parse_double(path, field + " quaternion", t(size_t(1 + i)));
    for (int i = 0; i < 3; ++i) im.tvec[i] = parse_double(path, field + " translation", t(size_t(5 + i)));
    im.camera_id = parse_id(path, field + " camera id", t(8));
    // The name runs from the tenth field to the end of the last one (COLMAP names have no
    // spaces, but be tolerant of them).
    im.name = line.substr(f[9].begin, f.back().end - f[9].begin);
    images.push_back(std::move(im));
    ++ln;  // the POINTS2D line that follows (possibly empty) is not used
  }
  check_declared_count(path, lines, "images", images.size());
  return images;
}

std::vector<ColmapImage> read_colmap_images_binary(const std::string& path) {
  ByteReader r(path, read_file_bytes(path));
  std::vector<ColmapImage> images;
  // id + 7 doubles + camera id + at least a NUL + point count
  const uint64_t n = checked_count(r, "image count", 4 + 56 + 4 + 1 + 8);
  for (uint64_t k = 0; k < n; ++k) {
    const std::string field = strprintf("image record %llu", (unsigned long long)k);
    ColmapImage im;
    im.id = r.get<uint32_t>(field + " id");
    const std::string named = strprintf("image %u", im.id);
    for (int i = 0; i < 4; ++i) im.qvec[i] = r.get<double>(named + " quaternion");
    for (int i = 0; i < 3; ++i) im.tvec[i] = r.get<double>(named + " translation");
    im.camera_id = r.get<uint32_t>(named + " camera id");
    im.name = r.get_cstring(named + " name");
    const uint64_t points = r.get<uint64_t>(named + " point count");
    if (points > r.remaining() / 24)
      throw_error(path, named,
                  strprintf("declares %llu 2D points but only %zu bytes follow (truncated)", (unsigned long long)points,
                            r.remaining()));
    r.skip(points * 24, named + " points");  // x, y (double), point3D id (int64)
    images.push_back(std::move(im));
  }
  if (r.remaining() != 0) throw_error(path, "", strprintf("%zu unexpected bytes after the last image", r.remaining()));
  return images;
}

ColmapSparseModel read_colmap_model(const std::string& model_dir) {
  ColmapSparseModel m;
  const std::string cams = model_dir_file(model_dir, "cameras"), ims = model_dir_file(model_dir, "images");
  m.cameras = cams.ends_with(".bin") ? read_colmap_cameras_binary(cams) : read_colmap_cameras_text(cams);
  m.images = ims.ends_with(".bin") ? read_colmap_images_binary(ims) : read_colmap_images_text(ims);
  return m;
}

Intrinsics colmap_intrinsics(const ColmapCamera& c, const std::string& file, const std::string& field) {
  Intrinsics k;
  k.width = c.width;
  k.height = c.height;
  const std::vector<double>& p = c.params;
  if (int(p.size()) != colmap_model_param_count(int(c.model)))
    throw_error(file, field,
                strprintf("%s takes %d parameters, got %zu", colmap_model_name(c.model),
                          colmap_model_param_count(int(c.model)), p.size()));
  switch (c.model) {
    case ColmapModel::kSimplePinhole:
    case ColmapModel::kSimpleRadial:
    case ColmapModel::kRadial:
      k.fx = k.fy = p[0];
      k.cx = p[1];
      k.cy = p[2];
      if (c.model != ColmapModel::kSimplePinhole) k.distortion.k1 = p[3];
      if (c.model == ColmapModel::kRadial) k.distortion.k2 = p[4];
      k.model = CameraModel::kOpenCV;
      break;
    case ColmapModel::kPinhole:
    case ColmapModel::kOpenCV:
    case ColmapModel::kOpenCVFisheye:
      k.fx = p[0];
      k.fy = p[1];
      k.cx = p[2];
      k.cy = p[3];
      if (c.model == ColmapModel::kOpenCV) {
        k.distortion.k1 = p[4];
        k.distortion.k2 = p[5];
        k.distortion.p1 = p[6];
        k.distortion.p2 = p[7];
        k.model = CameraModel::kOpenCV;
      } else if (c.model == ColmapModel::kOpenCVFisheye) {
        k.distortion.k1 = p[4];
        k.distortion.k2 = p[5];
        k.distortion.k3 = p[6];
        k.distortion.k4 = p[7];
        k.model = CameraModel::kFisheye;
      }
      break;
    default:
      throw_error(file, field,
                  std::string("camera model ") + colmap_model_name(c.model) + " is not supported; expected " +
                      kSupportedModels);
  }
  if (k.model == CameraModel::kOpenCV && k.distortion.is_zero()) k.model = CameraModel::kPinhole;
  if (!(k.fx > 0) || !(k.fy > 0) || !std::isfinite(k.fx) || !std::isfinite(k.fy))
    throw_error(file, field, strprintf("expected positive focal lengths, got %g, %g", k.fx, k.fy));
  if (!std::isfinite(k.cx) || !std::isfinite(k.cy)) throw_error(file, field, "expected a finite principal point");
  return k;
}

Pose colmap_camera_to_world(const ColmapImage& im, const std::string& file, const std::string& field) {
  if (!im.qvec.allFinite() || !im.tvec.allFinite())
    throw_error(file, field, "expected a finite quaternion and translation");
  const double norm = im.qvec.norm();
  if (!(norm > 1e-12)) throw_error(file, field, "zero quaternion; expected a unit rotation quaternion (qw qx qy qz)");
  const Eigen::Quaterniond q(im.qvec[0] / norm, im.qvec[1] / norm, im.qvec[2] / norm, im.qvec[3] / norm);
  const Eigen::Matrix3d r = q.toRotationMatrix();  // world -> camera
  Pose cv;
  cv.leftCols<3>() = r.transpose();
  cv.col(3) = -r.transpose() * im.tvec;
  return to_opengl(cv, PoseConvention::kOpenCV);
}

bool is_colmap_dataset(const std::string& spec) {
  Layout l;
  return find_layout(spec, &l);
}

Dataset load_colmap_dataset(const std::string& spec, const DatasetOptions& options) {
  const auto t0 = std::chrono::steady_clock::now();
  if (options.downscale < 1)
    throw_error(spec, "downscale", "expected an integer factor >= 1, got " + std::to_string(options.downscale));
  Layout layout;
  if (!find_layout(spec, &layout))
    throw_error(spec, "", "no COLMAP model; expected sparse/0 or sparse with cameras and images (.bin or .txt)");
  std::error_code ec;
  if (layout.image_dir.empty() || !fs::is_directory(layout.image_dir, ec))
    throw_error(spec, "images",
                "no image folder" + (layout.image_dir.empty() ? std::string() : " " + layout.image_dir.string()) +
                    "; expected the images beside the sparse model (DIR/images)");
  const ColmapSparseModel model = read_colmap_model(layout.model_dir.string());
  const std::string images_file = model_dir_file(layout.model_dir, "images");
  const std::string cameras_file = model_dir_file(layout.model_dir, "cameras");
  if (model.images.empty()) throw_error(images_file, "", "no images; expected at least one registered image");

  std::vector<const ColmapImage*> order;
  std::set<uint32_t> ids;
  for (const ColmapImage& im : model.images) {
    if (!ids.insert(im.id).second) throw_error(images_file, strprintf("image %u", im.id), "duplicate image id");
    order.push_back(&im);
  }
  std::stable_sort(order.begin(), order.end(),
                   [](const ColmapImage* a, const ColmapImage* b) { return a->name < b->name; });

  const std::string image_dir = layout.image_dir.string();
  std::vector<FrameSpec> specs(order.size());
  std::vector<View> views(order.size());
  for (size_t i = 0; i < order.size(); ++i) {
    const ColmapImage& im = *order[i];
    FrameSpec& s = specs[i];
    s.field = strprintf("image %u (\"%s\")", im.id, im.name.c_str());
    auto cam = model.cameras.find(im.camera_id);
    if (cam == model.cameras.end())
      throw_error(
          images_file, s.field,
          strprintf("camera id %u is not in %s; expected one of its camera ids", im.camera_id, cameras_file.c_str()));
    views[i].intrinsics = colmap_intrinsics(cam->second, cameras_file, strprintf("camera %u", cam->first));
    s.c2w = colmap_camera_to_world(im, images_file, s.field);
    const fs::path p = checked_relative_path(images_file, s.field, im.name, image_dir);
    if (!fs::is_regular_file(p, ec)) throw_error(images_file, s.field, "image file not found: expected " + p.string());
    s.image_path = p.string();
    s.name = fs::path(im.name).lexically_normal().replace_extension().generic_string();
  }
  probe_frames(spec, specs, options);
  for (size_t i = 0; i < specs.size(); ++i) {
    const Intrinsics& k = views[i].intrinsics;
    if (specs[i].info.width != k.width || specs[i].info.height != k.height)
      throw_error(
          images_file, specs[i].field,
          strprintf("%s is %dx%d but its camera %u is %dx%d; expected the calibrated size", specs[i].image_path.c_str(),
                    specs[i].info.width, specs[i].info.height, order[i]->camera_id, k.width, k.height));
    views[i].name = specs[i].name;
    views[i].c2w = specs[i].c2w;
  }
  load_frames(specs, options.downscale, views);

  Dataset ds;
  ds.source = spec;
  ds.background = options.background;
  ds.train = std::move(views);
  normalise_capture(ds, options.aabb_scale > 0 ? options.aabb_scale : kCaptureDefaultAabbScale);
  hold_out_test_views(ds, options.holdout_every);
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  log_info(strprintf("%s: COLMAP %s, %zu train + %zu test views, %.2f s", spec.c_str(),
                     images_file.ends_with(".bin") ? "binary" : "text", ds.train.size(), ds.test.size(), secs));
  return ds;
}

}  // namespace pleno
