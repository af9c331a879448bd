#include "core/dataset_blender.h"

#include <algorithm>
#include <cmath>
#include <exception>
#include <filesystem>
#include <limits>
#include <nlohmann/json.hpp>
#include <numbers>
#include <optional>

#include "core/error.h"
#include "core/file_util.h"
#include "core/image_io.h"
#include "core/log.h"
#include "core/thread_pool.h"

namespace fs = std::filesystem;
using json = nlohmann::json;

namespace pleno {
namespace {

constexpr const char* kSplits[3] = {"train", "val", "test"};

std::string transforms_path(const std::string& dir, const std::string& split) {
  return (fs::path(dir) / ("transforms_" + split + ".json")).string();
}

// ---- writing ----

bool same_intrinsics(const Intrinsics& a, const Intrinsics& b) {
  return a.width == b.width && a.height == b.height && a.fx == b.fx && a.fy == b.fy && a.cx == b.cx && a.cy == b.cy;
}

// camera_angle_x describes a centred camera with square pixels; anything else needs explicit keys.
bool needs_explicit_intrinsics(const Intrinsics& k, const Intrinsics& ref) {
  return !same_intrinsics(k, ref) || k.fx != k.fy || k.cx != 0.5 * k.width || k.cy != 0.5 * k.height;
}

json pose_to_json(const Pose& c2w) {
  json m = json::array();
  for (int r = 0; r < 3; ++r) m.push_back({c2w(r, 0), c2w(r, 1), c2w(r, 2), c2w(r, 3)});
  m.push_back({0.0, 0.0, 0.0, 1.0});
  return m;
}

void write_split(const std::vector<View>& views, const std::string& split, const std::string& dir,
                 const Intrinsics& ref) {
  json frames = json::array();
  for (size_t i = 0; i < views.size(); ++i) {
    const View& v = views[i];
    const std::string where = split + " view " + std::to_string(i) + " (" + v.name + ")";
    if (v.intrinsics.model != CameraModel::kPinhole || !v.intrinsics.distortion.is_zero())
      throw_error(dir, where, "the Blender format stores pinhole cameras without distortion only");
    if (v.image_u8.empty() == v.image_f.empty()) throw_error(dir, where, "expected exactly one of image_u8 / image_f");
    const int iw = v.image_u8.empty() ? v.image_f.width : v.image_u8.width;
    const int ih = v.image_u8.empty() ? v.image_f.height : v.image_u8.height;
    if (iw != v.width() || ih != v.height() || (v.channels() != 3 && v.channels() != 4))
      throw_error(dir, where, "image must be RGB or RGBA and match the intrinsics' size");
    if (!v.depth.empty() && v.depth.size() != size_t(v.width()) * v.height())
      throw_error(dir, where, "depth must have width x height entries");
    const std::string stem = "./" + split + "/r_" + std::to_string(i);
    json f = {{"file_path", stem}, {"transform_matrix", pose_to_json(v.c2w)}};
    if (!v.depth.empty()) f["depth_file_path"] = stem + "_depth.exr";
    if (needs_explicit_intrinsics(v.intrinsics, ref)) {
      f["w"] = v.width();
      f["h"] = v.height();
      f["fl_x"] = v.intrinsics.fx;
      f["fl_y"] = v.intrinsics.fy;
      f["cx"] = v.intrinsics.cx;
      f["cy"] = v.intrinsics.cy;
    }
    frames.push_back(std::move(f));
  }

  // Pixels first, JSON last: a folder whose JSON exists has all the files it names.
  std::vector<std::exception_ptr> errors(views.size());
  ThreadPool::global().parallel_for(int64_t(views.size()), [&](int64_t b, int64_t e, int) {
    for (int64_t i = b; i < e; ++i) {
      try {
        const View& v = views[i];
        const std::string stem = (fs::path(dir) / split / ("r_" + std::to_string(i))).string();
        if (!v.image_u8.empty())
          write_png(stem + ".png", v.image_u8);
        else
          write_png(stem + ".png", to_u16(v.image_f));
        if (!v.depth.empty()) {
          ExrImage exr;
          exr.width = v.width();
          exr.height = v.height();
          exr.names = {"Z"};
          exr.planes = {v.depth};
          write_exr(stem + "_depth.exr", exr);
        }
      } catch (...) {
        errors[i] = std::current_exception();
      }
    }
  });
  for (const auto& e : errors)
    if (e) std::rethrow_exception(e);

  json doc;
  doc["camera_angle_x"] = 2.0 * std::atan(0.5 * ref.width / ref.fx);
  doc["w"] = ref.width;
  doc["h"] = ref.height;
  doc["frames"] = std::move(frames);
  write_file_atomic(transforms_path(dir, split), doc.dump(4) + "\n");
}

// ---- reading ----

struct JsonFile {
  std::string path;
  json doc;
};

JsonFile read_json(const std::string& path) {
  JsonFile f{path, {}};
  const std::string text = read_file_text(path);
  try {
    f.doc = json::parse(text);
  } catch (const json::exception& e) {  // parse_error, or out_of_range for numbers like 1e999
    throw_error(path, "", std::string("invalid JSON: ") + e.what());
  }
  if (!f.doc.is_object()) throw_error(path, "", "expected a JSON object at the top level");
  return f;
}

// Optional number: frame key wins over top-level key. Errors name the field.
std::optional<double> number_key(const JsonFile& file, const json& frame, const std::string& frame_field,
                                 const char* key) {
  for (int level = 0; level < 2; ++level) {
    const json& obj = level == 0 ? frame : file.doc;
    auto it = obj.find(key);
    if (it == obj.end()) continue;
    const std::string field = level == 0 ? frame_field + "." + key : std::string(key);
    if (!it->is_number()) throw_error(file.path, field, "expected a number, got " + it->dump());
    const double v = it->get<double>();
    if (!std::isfinite(v)) throw_error(file.path, field, "expected a finite number");
    return v;
  }
  return std::nullopt;
}

// A path from the JSON, relative to the dataset folder and not leaving it.
fs::path checked_relative_path(const JsonFile& file, const std::string& field, const json& value,
                               const std::string& dir) {
  if (!value.is_string()) throw_error(file.path, field, "expected a string path, got " + value.dump());
  const std::string s = value.get<std::string>();
  if (s.empty()) throw_error(file.path, field, "expected a non-empty path");
  const fs::path p(s);
  if (p.is_absolute() || p.has_root_name() || p.has_root_directory())
    throw_error(file.path, field, "\"" + s + "\" is absolute; expected a path relative to the dataset folder");
  const fs::path norm = p.lexically_normal();
  if (!norm.empty() && *norm.begin() == "..")
    throw_error(file.path, field, "\"" + s + "\" leaves the dataset folder; expected a path inside it");
  return fs::path(dir) / norm;
}

// The Blender convention omits the extension ("./train/r_0"); try the name as written, then with
// the extensions we decode.
std::string find_image(const JsonFile& file, const std::string& field, const fs::path& p) {
  std::error_code ec;
  std::vector<std::string> tried;
  auto try_path = [&](const fs::path& c) {
    tried.push_back(c.string());
    return fs::is_regular_file(c, ec);
  };
  if (p.has_extension() && try_path(p)) return p.string();
  for (const char* ext : {".png", ".jpg", ".jpeg", ".exr", ".PNG", ".JPG"}) {
    fs::path c = p;
    c += ext;
    if (try_path(c)) return c.string();
  }
  std::string list;
  for (const auto& t : tried) list += (list.empty() ? "" : ", ") + t;
  throw_error(file.path, field, "image not found; tried " + list);
}

Pose parse_transform(const JsonFile& file, const std::string& field, const json& m) {
  if (!m.is_array() || m.size() != 4) throw_error(file.path, field, "expected a 4x4 matrix (array of 4 rows)");
  Eigen::Matrix4d mat;
  for (int r = 0; r < 4; ++r) {
    if (!m[r].is_array() || m[r].size() != 4)
      throw_error(file.path, field,
                  "expected a 4x4 matrix; row " + std::to_string(r) + " is not an array of 4 numbers");
    for (int c = 0; c < 4; ++c) {
      if (!m[r][c].is_number())
        throw_error(
            file.path, field,
            "expected numbers; entry [" + std::to_string(r) + "][" + std::to_string(c) + "] is " + m[r][c].dump());
      mat(r, c) = m[r][c].get<double>();
      if (!std::isfinite(mat(r, c)))
        throw_error(file.path, field,
                    "expected finite numbers; entry [" + std::to_string(r) + "][" + std::to_string(c) + "] is not");
    }
  }
  const Eigen::Vector4d last = mat.row(3);
  if ((last - Eigen::Vector4d(0, 0, 0, 1)).cwiseAbs().maxCoeff() > 1e-6)
    throw_error(file.path, field, "expected the last row to be [0, 0, 0, 1]");
  const Eigen::Matrix3d rot = mat.topLeftCorner<3, 3>();
  if ((rot.transpose() * rot - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() > 1e-3 || rot.determinant() < 0)
    throw_error(file.path, field,
                "expected a rigid camera-to-world transform (orthonormal rotation, no scale or mirror)");
  return mat.topRows<3>();
}

// Fixed-size frame description parsed from JSON before any pixel is read.
struct FrameSpec {
  std::string field;       // "frames[i]"
  std::string name;        // "train/r_0"
  std::string image_path;  // resolved, exists
  std::string depth_path;  // resolved or empty
  Pose c2w;
};

ImageU8 expand_grey_u8(ImageU8 img) {
  if (img.channels > 2) return img;
  const int out_c = img.channels == 1 ? 3 : 4;
  ImageU8 out(img.width, img.height, out_c);
  for (size_t i = 0; i < img.pixel_count(); ++i) {
    for (int c = 0; c < 3; ++c) out.data[i * out_c + c] = img.data[i * img.channels];
    if (out_c == 4) out.data[i * 4 + 3] = img.data[i * 2 + 1];
  }
  return out;
}

ImageF expand_grey_f(ImageF img) {
  if (img.channels > 2) return img;
  const int out_c = img.channels == 1 ? 3 : 4;
  ImageF out(img.width, img.height, out_c);
  for (size_t i = 0; i < img.pixel_count(); ++i) {
    for (int c = 0; c < 3; ++c) out.data[i * out_c + c] = img.data[i * img.channels];
    if (out_c == 4) out.data[i * 4 + 3] = img.data[i * 2 + 1];
  }
  return out;
}

void load_pixels(const JsonFile& file, const FrameSpec& spec, bool load_depth, View* v) {
  const ImageInfo info = probe_image(spec.image_path);
  if (info.format == ImageFormat::kExr || info.bits == 16)
    v->image_f = expand_grey_f(read_image(spec.image_path));
  else
    v->image_u8 = expand_grey_u8(read_image_u8(spec.image_path));
  if (v->channels() != 3 && v->channels() != 4)
    throw_error(spec.image_path, "channels", "expected 1 to 4 channels, got " + std::to_string(v->channels()));
  const int w = v->image_u8.empty() ? v->image_f.width : v->image_u8.width;
  const int h = v->image_u8.empty() ? v->image_f.height : v->image_u8.height;
  if (!load_depth || spec.depth_path.empty()) return;
  const ExrImage exr = read_exr(spec.depth_path);
  const int z = exr.find("Z");
  if (z < 0) throw_error(spec.depth_path, "channels", "expected a depth channel named Z");
  if (exr.width != w || exr.height != h)
    throw_error(
        spec.depth_path, "size",
        strprintf("depth is %dx%d but the image %s is %dx%d", exr.width, exr.height, spec.image_path.c_str(), w, h));
  for (float d : exr.planes[z])
    if (std::isnan(d) || d < 0)
      throw_error(spec.depth_path, "Z", "expected depths >= 0 or +inf (no hit); found NaN or a negative value");
  v->depth = exr.planes[z];
}

// Intrinsics from the image size and the JSON keys (frame keys override top-level ones).
Intrinsics frame_intrinsics(const JsonFile& file, const json& frame, const std::string& field,
                            const std::string& image_path, int w, int h) {
  for (const char* key : {"w", "h"}) {
    std::optional<double> s = number_key(file, frame, field, key);
    const int actual = key[0] == 'w' ? w : h;
    if (s && *s != actual)
      throw_error(file.path, std::string(key),
                  strprintf("says %g pixels but %s is %dx%d", *s, image_path.c_str(), w, h));
  }
  Intrinsics k;
  k.width = w;
  k.height = h;
  std::optional<double> fl_x = number_key(file, frame, field, "fl_x");
  std::optional<double> angle_x = number_key(file, frame, field, "camera_angle_x");
  if (angle_x && !(*angle_x > 0 && *angle_x < std::numbers::pi))
    throw_error(file.path, "camera_angle_x",
                strprintf("expected a field of view in (0, pi) radians, got %g", *angle_x));
  if (fl_x)
    k.fx = *fl_x;
  else if (angle_x)
    k.fx = focal_from_fov(*angle_x, w);
  else
    throw_error(file.path, "camera_angle_x",
                "missing; expected the horizontal field of view in radians (or fl_x in pixels)");
  std::optional<double> fl_y = number_key(file, frame, field, "fl_y");
  std::optional<double> angle_y = number_key(file, frame, field, "camera_angle_y");
  if (angle_y && !(*angle_y > 0 && *angle_y < std::numbers::pi))
    throw_error(file.path, "camera_angle_y",
                strprintf("expected a field of view in (0, pi) radians, got %g", *angle_y));
  k.fy = fl_y ? *fl_y : angle_y ? focal_from_fov(*angle_y, h) : k.fx;
  if (!(k.fx > 0) || !(k.fy > 0))
    throw_error(file.path, fl_x ? "fl_x" : "fl_y", "expected a positive focal length in pixels");
  k.cx = number_key(file, frame, field, "cx").value_or(0.5 * w);
  k.cy = number_key(file, frame, field, "cy").value_or(0.5 * h);
  return k;
}

std::vector<View> load_split(const std::string& dir, const std::string& split, const DatasetOptions& options) {
  const JsonFile file = read_json(transforms_path(dir, split));
  auto frames_it = file.doc.find("frames");
  if (frames_it == file.doc.end()) throw_error(file.path, "frames", "missing; expected an array of frames");
  if (!frames_it->is_array()) throw_error(file.path, "frames", "expected an array of frames");
  if (frames_it->empty()) throw_error(file.path, "frames", "is empty; expected at least one frame");
  const json& frames = *frames_it;

  std::vector<FrameSpec> specs(frames.size());
  for (size_t i = 0; i < frames.size(); ++i) {
    const json& f = frames[i];
    FrameSpec& s = specs[i];
    s.field = "frames[" + std::to_string(i) + "]";
    if (!f.is_object()) throw_error(file.path, s.field, "expected an object with file_path and transform_matrix");
    auto fp = f.find("file_path");
    if (fp == f.end()) throw_error(file.path, s.field + ".file_path", "missing; expected the image path");
    auto tm = f.find("transform_matrix");
    if (tm == f.end())
      throw_error(file.path, s.field + ".transform_matrix", "missing; expected a 4x4 camera-to-world matrix");
    s.c2w = parse_transform(file, s.field + ".transform_matrix", *tm);
    const fs::path p = checked_relative_path(file, s.field + ".file_path", *fp, dir);
    s.image_path = find_image(file, s.field + ".file_path", p);
    s.name = fs::path(fp->get<std::string>()).lexically_normal().replace_extension().generic_string();
    auto dp = f.find("depth_file_path");
    if (dp != f.end() && options.load_depth) {
      const fs::path d = checked_relative_path(file, s.field + ".depth_file_path", *dp, dir);
      std::error_code ec;
      if (!fs::is_regular_file(d, ec))
        throw_error(file.path, s.field + ".depth_file_path", "depth file not found: " + d.string());
      s.depth_path = d.string();
    }
  }

  // Decoding dominates; frames are independent. Errors are kept per frame and the first by frame
  // order is reported, so the message does not depend on thread timing.
  std::vector<View> views(frames.size());
  std::vector<std::exception_ptr> errors(frames.size());
  ThreadPool::global().parallel_for(int64_t(frames.size()), [&](int64_t b, int64_t e, int) {
    for (int64_t i = b; i < e; ++i) {
      try {
        View& v = views[i];
        v.name = specs[i].name;
        v.c2w = specs[i].c2w;
        load_pixels(file, specs[i], options.load_depth, &v);
        const int w = v.image_u8.empty() ? v.image_f.width : v.image_u8.width;
        const int h = v.image_u8.empty() ? v.image_f.height : v.image_u8.height;
        v.intrinsics = frame_intrinsics(file, frames[i], specs[i].field, specs[i].image_path, w, h);
      } catch (...) {
        errors[i] = std::current_exception();
      }
    }
  });
  for (const auto& e : errors)
    if (e) std::rethrow_exception(e);

  for (size_t i = 1; i < views.size(); ++i)
    if (views[i].width() != views[0].width() || views[i].height() != views[0].height())
      throw_error(specs[i].image_path, "size",
                  strprintf("image is %dx%d but %s, the first frame of %s, is %dx%d; expected one size per split",
                            views[i].width(), views[i].height(), specs[0].image_path.c_str(), file.path.c_str(),
                            views[0].width(), views[0].height()));

  if (options.downscale != 1) {
    ThreadPool::global().parallel_for(int64_t(views.size()), [&](int64_t b, int64_t e, int) {
      for (int64_t i = b; i < e; ++i) downscale_view(views[i], options.downscale);
    });
  }
  return views;
}

}  // namespace

bool is_blender_dataset(const std::string& dir) {
  std::error_code ec;
  return fs::is_regular_file(transforms_path(dir, "train"), ec);
}

void write_blender_dataset(const Dataset& dataset, const std::string& dir) {
  if (dataset.train.empty()) throw_error(dir, "train", "the dataset has no train views to write");
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) throw_error(dir, "", "cannot create directory: " + ec.message());
  const Intrinsics& ref = dataset.train.front().intrinsics;
  if (!(ref.fx > 0) || ref.width <= 0) throw_error(dir, "train view 0", "expected a positive focal length and width");
  const std::vector<View>* splits[3] = {&dataset.train, &dataset.val, &dataset.test};
  for (int s = 0; s < 3; ++s) {
    if (!splits[s]->empty()) {
      write_split(*splits[s], kSplits[s], dir, ref);
    } else {
      fs::remove(transforms_path(dir, kSplits[s]), ec);
    }
  }
}

Dataset load_blender_dataset(const std::string& dir, const DatasetOptions& options) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) throw_error(dir, "", "not a directory; expected a Blender dataset folder");
  if (!is_blender_dataset(dir))
    throw_error(dir, "", "no transforms_train.json; expected a Blender / NeRF-synthetic dataset folder");
  if (options.downscale < 1)
    throw_error(dir, "downscale", "expected an integer factor >= 1, got " + std::to_string(options.downscale));
  Dataset ds;
  ds.source = dir;
  ds.aabb = Eigen::AlignedBox3d(Eigen::Vector3d::Constant(-1.5), Eigen::Vector3d::Constant(1.5));
  ds.near = 0.0;
  std::vector<View>* splits[3] = {&ds.train, &ds.val, &ds.test};
  for (int s = 0; s < 3; ++s) {
    if (s > 0 && !fs::is_regular_file(transforms_path(dir, kSplits[s]), ec)) continue;
    *splits[s] = load_split(dir, kSplits[s], options);
  }
  if (ds.test.empty()) log_warn(dir + ": no transforms_test.json; the dataset has no test views");
  return ds;
}

}  // namespace pleno
