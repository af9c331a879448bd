#include "core/data/dataset_llff.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>

#include "core/data/dataset_common.h"
#include "core/util/error.h"
#include "core/util/file_util.h"
#include "core/util/log.h"

namespace fs = std::filesystem;

namespace pleno {
namespace {

// Value of 'key' in the header dict: the text after "'key':" up to the next ',' at depth 0 or '}'.
std::string header_value(const std::string& path, const std::string& header, const std::string& key) {
  const std::string k = "'" + key + "'";
  const size_t at = header.find(k);
  if (at == std::string::npos) throw_error(path, "header", "no '" + key + "' entry in the .npy header");
  size_t i = header.find(':', at + k.size());
  if (i == std::string::npos) throw_error(path, "header", "malformed '" + key + "' entry");
  ++i;
  int depth = 0;
  size_t j = i;
  for (; j < header.size(); ++j) {
    const char c = header[j];
    if (c == '(' || c == '[') ++depth;
    if (c == ')' || c == ']') --depth;
    if ((c == ',' && depth == 0) || (c == '}' && depth <= 0)) break;
  }
  std::string v = header.substr(i, j - i);
  v.erase(0, v.find_first_not_of(" "));
  v.erase(v.find_last_not_of(" ") + 1);
  return v;
}

std::vector<std::string> sorted_images(const fs::path& dir) {
  std::vector<std::string> names;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    if (!e.is_regular_file()) continue;
    std::string ext = e.path().extension().string();
    for (char& c : ext) c = char(std::tolower(static_cast<unsigned char>(c)));
    if (ext == ".jpg" || ext == ".jpeg" || ext == ".png") names.push_back(e.path().filename().string());
  }
  std::sort(names.begin(), names.end());
  return names;
}

}  // namespace

NpyArray read_npy(const std::string& path) {
  const std::vector<uint8_t> b = read_file_bytes(path);
  if (b.size() < 10 || std::memcmp(b.data(), "\x93NUMPY", 6) != 0)
    throw_error(path, "", "not a NumPy .npy file (expected the \\x93NUMPY magic)");
  const int major = b[6];
  size_t header_len = 0, offset = 0;
  if (major == 1) {
    header_len = size_t(b[8]) | (size_t(b[9]) << 8);
    offset = 10;
  } else if (major == 2 || major == 3) {
    if (b.size() < 12) throw_error(path, "header", "truncated");
    header_len = size_t(b[8]) | (size_t(b[9]) << 8) | (size_t(b[10]) << 16) | (size_t(b[11]) << 24);
    offset = 12;
  } else {
    throw_error(path, "version", strprintf("unsupported .npy format version %d (expected 1, 2 or 3)", major));
  }
  if (b.size() < offset + header_len) throw_error(path, "header", "truncated (the header runs past the end)");
  const std::string header(reinterpret_cast<const char*>(b.data() + offset), header_len);
  const std::string descr = header_value(path, header, "descr");
  size_t item = 0;
  if (descr == "'<f8'" || descr == "'float64'") item = 8;
  else if (descr == "'<f4'" || descr == "'float32'") item = 4;
  else throw_error(path, "descr", "dtype " + descr + "; expected little-endian float64 '<f8' or float32 '<f4'");
  const std::string fortran = header_value(path, header, "fortran_order");
  if (fortran != "False") throw_error(path, "fortran_order", "expected False (C order), got " + fortran);
  const std::string shape = header_value(path, header, "shape");
  NpyArray a;
  {
    size_t i = 0;
    while (i < shape.size()) {
      if (std::isdigit(static_cast<unsigned char>(shape[i]))) {
        size_t j = i;
        while (j < shape.size() && std::isdigit(static_cast<unsigned char>(shape[j]))) ++j;
        a.shape.push_back(size_t(std::stoull(shape.substr(i, j - i))));
        i = j;
      } else {
        ++i;
      }
    }
  }
  size_t count = 1;
  for (size_t d : a.shape) {
    if (d != 0 && count > (size_t(1) << 40) / d) throw_error(path, "shape", "implausibly large: " + shape);
    count *= d;
  }
  const size_t data_at = offset + header_len;
  if (b.size() - data_at < count * item)
    throw_error(path, "data",
                strprintf("truncated: shape %s needs %zu bytes of data, the file has %zu", shape.c_str(), count * item,
                          b.size() - data_at));
  a.data.resize(count);
  for (size_t i = 0; i < count; ++i) {
    if (item == 8) {
      double v;
      std::memcpy(&v, b.data() + data_at + i * 8, 8);
      a.data[i] = v;
    } else {
      float v;
      std::memcpy(&v, b.data() + data_at + i * 4, 4);
      a.data[i] = v;
    }
  }
  return a;
}

bool is_llff_dataset(const std::string& spec) {
  std::error_code ec;
  return fs::is_directory(spec, ec) && fs::is_regular_file(fs::path(spec) / "poses_bounds.npy", ec);
}

Dataset load_llff_dataset(const std::string& spec, const DatasetOptions& options) {
  const auto t0 = std::chrono::steady_clock::now();
  if (options.downscale < 1)
    throw_error(spec, "downscale", "expected an integer factor >= 1, got " + std::to_string(options.downscale));
  const fs::path dir(spec);
  const std::string npy = (dir / "poses_bounds.npy").string();
  const NpyArray a = read_npy(npy);
  if (a.shape.size() != 2 || a.shape[1] != 17 || a.shape[0] == 0)
    throw_error(npy, "shape", "expected N x 17 (a 3x5 pose and near, far per image), got " +
                                  [&] {
                                    std::string s = "(";
                                    for (size_t i = 0; i < a.shape.size(); ++i) s += (i ? ", " : "") + std::to_string(a.shape[i]);
                                    return s + ")";
                                  }());
  const size_t n = a.shape[0];
  std::error_code ec;
  int shrink = options.downscale;
  fs::path image_dir = dir / "images";
  if (options.downscale > 1 && fs::is_directory(dir / ("images_" + std::to_string(options.downscale)), ec)) {
    image_dir = dir / ("images_" + std::to_string(options.downscale));
    shrink = 1;
  }
  if (!fs::is_directory(image_dir, ec)) throw_error(spec, "images", "no image folder " + image_dir.string());
  const std::vector<std::string> names = sorted_images(image_dir);
  if (names.size() != n)
    throw_error(npy, "rows",
                strprintf("%zu poses but %zu images in %s; expected one row per image (sorted by name)", n,
                          names.size(), image_dir.string().c_str()));

  std::vector<FrameSpec> specs(n);
  std::vector<double> nears(n), fars(n), hs(n), ws(n), fs_(n);
  for (size_t i = 0; i < n; ++i) {
    const double* r = &a.data[i * 17];
    const std::string field = strprintf("row %zu (%s)", i, names[i].c_str());
    for (int k = 0; k < 17; ++k)
      if (!std::isfinite(r[k])) throw_error(npy, field, "expected finite values");
    Eigen::Matrix<double, 3, 5> m;
    for (int row = 0; row < 3; ++row)
      for (int c = 0; c < 5; ++c) m(row, c) = r[row * 5 + c];
    Pose p;
    p.col(0) = m.col(1);
    p.col(1) = -m.col(0);
    p.col(2) = m.col(2);
    p.col(3) = m.col(3);
    const Eigen::Matrix3d rot = p.leftCols<3>();
    if ((rot.transpose() * rot - Eigen::Matrix3d::Identity()).norm() > 1e-3 || rot.determinant() < 0)
      throw_error(npy, field, "the 3x3 part is not a rotation (expected orthonormal down, right, back axes)");
    hs[i] = m(0, 4);
    ws[i] = m(1, 4);
    fs_[i] = m(2, 4);
    if (!(hs[i] >= 1 && ws[i] >= 1 && fs_[i] > 0))
      throw_error(npy, field, strprintf("height %g, width %g, focal %g; expected positive values", hs[i], ws[i], fs_[i]));
    nears[i] = r[15];
    fars[i] = r[16];
    if (!(nears[i] > 0 && fars[i] > nears[i]))
      throw_error(npy, field, strprintf("bounds near %g, far %g; expected 0 < near < far", nears[i], fars[i]));
    FrameSpec& s = specs[i];
    s.field = field;
    s.name = fs::path(names[i]).replace_extension().string();
    s.image_path = (image_dir / names[i]).string();
    s.c2w = p;
  }
  DatasetOptions probe_opts = options;
  probe_opts.downscale = shrink;
  probe_frames(spec, specs, probe_opts);
  std::vector<View> views(n);
  for (size_t i = 0; i < n; ++i) {
    const int w = specs[i].info.width, h = specs[i].info.height;
    const double ratio = w / ws[i];
    if (std::abs(h / hs[i] - ratio) > 0.01 * ratio + 1.0 / hs[i])
      throw_error(npy, specs[i].field,
                  strprintf("%s is %dx%d but the row says %gx%g (width x height); expected the same aspect ratio",
                            specs[i].image_path.c_str(), w, h, ws[i], hs[i]));
    Intrinsics& k = views[i].intrinsics;
    k.width = w;
    k.height = h;
    k.fx = k.fy = fs_[i] * ratio;
    k.cx = 0.5 * w;
    k.cy = 0.5 * h;
    views[i].name = specs[i].name;
    views[i].c2w = specs[i].c2w;
  }
  load_frames(specs, shrink, views);

  // Normalisation (header comment).
  CaptureNormalisation norm;
  Eigen::Vector3d up = Eigen::Vector3d::Zero(), fwd = Eigen::Vector3d::Zero(), centroid = Eigen::Vector3d::Zero();
  double mid = 0;
  for (size_t i = 0; i < n; ++i) {
    up += views[i].c2w.col(1);
    fwd += -views[i].c2w.col(2);
    centroid += views[i].c2w.col(3);
    mid += 0.5 * (nears[i] + fars[i]);
  }
  centroid /= double(n);
  mid /= double(n);
  if (up.norm() > 1e-9) norm.rotation = Eigen::Quaterniond::FromTwoVectors(up, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  norm.centre = centroid + (fwd.norm() > 1e-9 ? fwd.normalized() : Eigen::Vector3d::Zero()) * mid;
  double dist = 0;
  for (const View& v : views) dist += (v.c2w.col(3) - norm.centre).norm();
  dist /= double(n);
  norm.scale = dist > 1e-12 ? kCaptureCameraRadius / dist : 1.0;
  for (View& v : views) v.c2w = norm.apply(v.c2w);

  Dataset ds;
  ds.source = spec;
  ds.background = options.background;
  ds.train = std::move(views);
  const double aabb_scale = options.aabb_scale > 0 ? options.aabb_scale : kCaptureDefaultAabbScale;
  ds.aabb = ngp_scene_box(kNgpDefaultScale, Eigen::Vector3d::Constant(kNgpDefaultOffset), aabb_scale);
  ds.aabb_scale = aabb_scale;
  ds.near = 0;
  hold_out_test_views(ds, options.holdout_every);
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  log_info(strprintf("%s: LLFF, %zu train + %zu test views from %s, depth bounds %.3g..%.3g, %.2f s", spec.c_str(),
                     ds.train.size(), ds.test.size(), image_dir.filename().string().c_str(),
                     *std::min_element(nears.begin(), nears.end()), *std::max_element(fars.begin(), fars.end()), secs));
  return ds;
}

}  // namespace pleno
