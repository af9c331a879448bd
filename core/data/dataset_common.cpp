#include "core/data/dataset_common.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <exception>
#include <numbers>

#include "core/camera/pose_json.h"
#include "core/util/error.h"
#include "core/util/file_util.h"
#include "core/util/log.h"
#include "core/util/thread_pool.h"

namespace fs = std::filesystem;
using json = nlohmann::json;

namespace pleno {

// ---- JSON ----

std::optional<double> number_key(const JsonFile& file, const json& frame, const std::string& frame_field,
                                 const char* key, std::string* where) {
  // The frame's key wins over the top-level key.
  for (const JsonField& obj : {JsonField(frame, file.path, frame_field), JsonField(file)}) {
    if (!obj.value().is_object() || !obj.value().contains(key)) continue;
    const JsonField v = obj.member(key);
    if (where) *where = v.field();
    return v.number();
  }
  if (where) *where = key;
  return std::nullopt;
}

const json& frames_array(const JsonFile& file) {
  const JsonField frames = JsonField(file).member("frames", "expected an array of frames");
  const json& a = frames.array("an array of frames");
  if (a.empty()) frames.fail("is empty; expected at least one frame");
  return a;
}

// ---- paths ----

fs::path checked_relative_path(const std::string& file, const std::string& field, const std::string& s,
                               const std::string& dir) {
  if (s.empty()) throw_error(file, field, "expected a non-empty path");
  for (const char c : s)
    if (static_cast<unsigned char>(c) < 0x20)
      throw_error(file, field, strprintf("contains the control character 0x%02x; expected a plain path", unsigned(c)));
  const fs::path p(s);
  if (p.is_absolute() || p.has_root_name() || p.has_root_directory())
    throw_error(file, field, "\"" + s + "\" is absolute; expected a path relative to the dataset folder");
  const fs::path norm = p.lexically_normal();
  if (!norm.empty() && *norm.begin() == "..")
    throw_error(file, field, "\"" + s + "\" leaves the dataset folder; expected a path inside it");
  return fs::path(dir) / norm;
}

fs::path checked_relative_path(const JsonFile& file, const std::string& field, const json& value,
                               const std::string& dir) {
  if (!value.is_string()) throw_error(file.path, field, "expected a string path, got " + value.dump());
  return checked_relative_path(file.path, field, value.get<std::string>(), dir);
}

namespace {
// Candidates find_image tries, in order.
std::vector<fs::path> image_candidates(const fs::path& p) {
  std::vector<fs::path> out;
  if (p.has_extension()) out.push_back(p);
  for (const char* ext : {".png", ".jpg", ".jpeg", ".exr", ".PNG", ".JPG"}) {
    fs::path c = p;
    c += ext;
    out.push_back(c);
  }
  return out;
}
}  // namespace

std::string find_image_if_exists(const fs::path& p) {
  std::error_code ec;
  for (const fs::path& c : image_candidates(p))
    if (fs::is_regular_file(c, ec)) return c.string();
  return "";
}

std::string find_image(const std::string& file, const std::string& field, const fs::path& p) {
  const std::string found = find_image_if_exists(p);
  if (!found.empty()) return found;
  std::string list;
  for (const auto& t : image_candidates(p)) list += (list.empty() ? "" : ", ") + t.string();
  throw_error(file, field, "image not found; tried " + list);
}

// ---- images ----

namespace {

bool decodes_to_float(const ImageInfo& info) {
  return info.format == ImageFormat::kExr || info.bits == 16;
}

int kept_channels(const ImageInfo& info) {
  if (info.channels <= 1) return 3;
  if (info.channels == 2) return 4;
  return std::min(info.channels, 4);
}

template <class T>
Image<T> expand_grey(Image<T> img) {
  if (img.channels > 2) return img;
  const int out_c = img.channels == 1 ? 3 : 4;
  Image<T> out(img.width, img.height, out_c);
  for (size_t i = 0; i < img.pixel_count(); ++i) {
    for (int c = 0; c < 3; ++c) out.data[i * out_c + c] = img.data[i * img.channels];
    if (out_c == 4) out.data[i * 4 + 3] = img.data[i * 2 + 1];
  }
  return out;
}

std::string gib(uint64_t bytes) {
  return strprintf("%.2f GiB", double(bytes) / double(uint64_t(1) << 30));
}

}  // namespace

uint64_t kept_image_bytes(const ImageInfo& info, int downscale) {
  const int d = std::max(1, downscale);
  const uint64_t w = uint64_t(std::max(0, info.width)) / d, h = uint64_t(std::max(0, info.height)) / d;
  return w * h * uint64_t(kept_channels(info)) * (decodes_to_float(info) ? 4u : 1u);
}

void parallel_for_each_index(int64_t n, const std::function<void(int64_t)>& fn) {
  std::vector<std::exception_ptr> errors(size_t(std::max<int64_t>(n, 0)));
  ThreadPool::global().parallel_for(n, [&](int64_t b, int64_t e, int) {
    for (int64_t i = b; i < e; ++i) {
      try {
        fn(i);
      } catch (...) {
        errors[size_t(i)] = std::current_exception();
      }
    }
  });
  for (const auto& e : errors)
    if (e) std::rethrow_exception(e);
}

void load_frames(const std::vector<FrameSpec>& specs, int downscale, std::vector<View>& views) {
  parallel_for_each_index(int64_t(views.size()), [&](int64_t i) {
    load_pixels(specs[size_t(i)], /*load_depth=*/false, &views[size_t(i)]);
    downscale_view(views[size_t(i)], downscale);
  });
}

void probe_frames(const std::string& source, std::vector<FrameSpec>& frames, const DatasetOptions& options) {
  parallel_for_each_index(int64_t(frames.size()),
                          [&](int64_t i) { frames[size_t(i)].info = probe_image(frames[size_t(i)].image_path); });
  auto total = [&](int d) {
    uint64_t sum = 0;
    for (const FrameSpec& f : frames) sum += kept_image_bytes(f.info, d);
    return sum;
  };
  const int d = std::max(1, options.downscale);
  const uint64_t need = total(d);
  if (need <= options.max_image_bytes) return;
  std::string hint = "no downscale up to 64 fits; raise the budget or use fewer images";
  for (int k = d + 1; k <= 64; ++k) {
    if (total(k) <= options.max_image_bytes) {
      hint = strprintf("try --downscale %d (%s)", k, gib(total(k)).c_str());
      break;
    }
  }
  throw_error(source, "images",
              strprintf("%zu images need %s of memory at downscale %d, over the budget of %s "
                        "(DatasetOptions::max_image_bytes); %s",
                        frames.size(), gib(need).c_str(), d, gib(options.max_image_bytes).c_str(), hint.c_str()));
}

void load_pixels(const FrameSpec& spec, bool load_depth, View* v) {
  const ImageInfo info = spec.info.width > 0 ? spec.info : probe_image(spec.image_path);
  if (decodes_to_float(info))
    v->image_f = expand_grey(read_image(spec.image_path));
  else
    v->image_u8 = expand_grey(read_image_u8(spec.image_path));
  if (v->channels() != 3 && v->channels() != 4)
    throw_error(spec.image_path, "channels", "expected 1 to 4 channels, got " + std::to_string(v->channels()));
  const int w = v->image_u8.empty() ? v->image_f.width : v->image_u8.width;
  const int h = v->image_u8.empty() ? v->image_f.height : v->image_u8.height;
  if (spec.info.width > 0 && (w != spec.info.width || h != spec.info.height))
    throw_error(spec.image_path, "size",
                strprintf("decoded %dx%d but the header says %dx%d", w, h, spec.info.width, spec.info.height));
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

Intrinsics frame_intrinsics(const JsonFile& file, const json& frame, const std::string& field,
                            const std::string& image_path, int w, int h) {
  for (const char* key : {"w", "h"}) {
    std::string at;
    const std::optional<double> s = number_key(file, frame, field, key, &at);
    if (!s) continue;
    if (!(*s >= 1) || *s != std::floor(*s))
      throw_error(file.path, at, strprintf("expected a positive whole number of pixels, got %g", *s));
    const int actual = key[0] == 'w' ? w : h;
    if (*s != actual)
      throw_error(file.path, at,
                  strprintf("says %g pixels but %s is %dx%d; expected the image's size", *s, image_path.c_str(), w, h));
  }
  auto positive_focal = [&](const std::optional<double>& v, const std::string& at) {
    if (v && !(*v > 0)) throw_error(file.path, at, strprintf("expected a positive focal length in pixels, got %g", *v));
  };
  auto field_of_view = [&](const std::optional<double>& v, const std::string& at) {
    if (v && !(*v > 0 && *v < std::numbers::pi))
      throw_error(file.path, at, strprintf("expected a field of view in (0, pi) radians, got %g", *v));
  };
  Intrinsics k;
  k.width = w;
  k.height = h;
  std::string fl_x_at, angle_x_at, fl_y_at, angle_y_at;
  const std::optional<double> fl_x = number_key(file, frame, field, "fl_x", &fl_x_at);
  const std::optional<double> angle_x = number_key(file, frame, field, "camera_angle_x", &angle_x_at);
  const std::optional<double> fl_y = number_key(file, frame, field, "fl_y", &fl_y_at);
  const std::optional<double> angle_y = number_key(file, frame, field, "camera_angle_y", &angle_y_at);
  positive_focal(fl_x, fl_x_at);
  positive_focal(fl_y, fl_y_at);
  field_of_view(angle_x, angle_x_at);
  field_of_view(angle_y, angle_y_at);
  if (fl_x)
    k.fx = *fl_x;
  else if (angle_x)
    k.fx = focal_from_fov(*angle_x, w);
  else
    throw_error(file.path, "camera_angle_x",
                "missing (neither " + field + " nor the top level has it, nor fl_x); expected the horizontal field of "
                "view in radians (or fl_x in pixels)");
  k.fy = fl_y ? *fl_y : angle_y ? focal_from_fov(*angle_y, h) : k.fx;
  if (!(k.fx > 0) || !(k.fy > 0) || !std::isfinite(k.fx) || !std::isfinite(k.fy))
    throw_error(file.path, fl_x ? fl_x_at : angle_x_at,
                strprintf("gives focal lengths %g, %g; expected positive finite focal lengths", k.fx, k.fy));
  k.cx = number_key(file, frame, field, "cx").value_or(0.5 * w);
  k.cy = number_key(file, frame, field, "cy").value_or(0.5 * h);
  return k;
}

// ---- splits ----

void hold_out_test_views(Dataset& ds, int every) {
  if (every <= 0 || !ds.test.empty() || ds.train.size() < 2) return;
  std::vector<View> train;
  for (size_t i = 0; i < ds.train.size(); ++i)
    (i % size_t(every) == 0 ? ds.test : train).push_back(std::move(ds.train[i]));
  ds.train = std::move(train);
}

// ---- scene box and normalisation ----

Eigen::AlignedBox3d ngp_scene_box(double scale, const Eigen::Vector3d& offset, double aabb_scale) {
  const Eigen::Vector3d lo = Eigen::Vector3d::Constant(0.5 - 0.5 * aabb_scale);
  const Eigen::Vector3d hi = Eigen::Vector3d::Constant(0.5 + 0.5 * aabb_scale);
  return Eigen::AlignedBox3d((lo - offset) / scale, (hi - offset) / scale);
}

Pose CaptureNormalisation::apply(const Pose& c2w) const {
  Pose out;
  out.leftCols<3>() = rotation * c2w.leftCols<3>();
  out.col(3) = scale * (rotation * (c2w.col(3) - centre));
  return out;
}

CaptureNormalisation compute_capture_normalisation(const std::vector<Pose>& c2w) {
  CaptureNormalisation n;
  if (c2w.empty()) return n;
  const double count = double(c2w.size());
  Eigen::Vector3d up = Eigen::Vector3d::Zero(), centroid = Eigen::Vector3d::Zero();
  Eigen::Matrix3d a = Eigen::Matrix3d::Zero();
  Eigen::Vector3d b = Eigen::Vector3d::Zero();
  for (const Pose& p : c2w) {
    up += p.col(1);
    centroid += p.col(3);
    const Eigen::Vector3d d = (-p.col(2)).normalized();  // OpenGL cameras look down -z
    const Eigen::Matrix3d perp = Eigen::Matrix3d::Identity() - d * d.transpose();
    a += perp;
    b += perp * p.col(3);
  }
  centroid /= count;
  if (up.norm() > 1e-9)
    n.rotation = Eigen::Quaterniond::FromTwoVectors(up, Eigen::Vector3d::UnitZ()).toRotationMatrix();

  n.centre = centroid;
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(a / count);
  if (c2w.size() >= 2 && eig.eigenvalues().minCoeff() >= 0.02) {
    const Eigen::Vector3d focus = a.ldlt().solve(b);
    double ahead = 0;  // mean signed distance of the focus along the optical axes
    for (const Pose& p : c2w) ahead += (focus - p.col(3)).dot((-p.col(2)).normalized());
    if (focus.allFinite() && ahead > 0) {
      n.centre = focus;
      n.centre_from_axes = true;
    }
  }
  double mean_dist = 0;
  for (const Pose& p : c2w) mean_dist += (p.col(3) - n.centre).norm();
  mean_dist /= count;
  n.scale = mean_dist > 1e-12 ? kCaptureCameraRadius / mean_dist : 1.0;
  return n;
}

void normalise_capture(Dataset& ds, double aabb_scale) {
  std::vector<Pose> poses;
  for (const auto* split : {&ds.train, &ds.val, &ds.test})
    for (const View& v : *split) poses.push_back(v.c2w);
  const CaptureNormalisation n = compute_capture_normalisation(poses);
  for (auto* split : {&ds.train, &ds.val, &ds.test})
    for (View& v : *split) v.c2w = n.apply(v.c2w);
  ds.aabb = ngp_scene_box(kNgpDefaultScale, Eigen::Vector3d::Constant(kNgpDefaultOffset), aabb_scale);
  ds.aabb_scale = aabb_scale;
  ds.near = 0.0;
  log_debug(strprintf("%s: normalised %zu cameras: centre (%g, %g, %g) from %s, scale %g, box half-size %g",
                      ds.source.c_str(), poses.size(), n.centre.x(), n.centre.y(), n.centre.z(),
                      n.centre_from_axes ? "the optical axes" : "the camera centroid", n.scale, ds.aabb.max().x()));
}

FrameEntry parse_frame_entry(const JsonFile& file, const nlohmann::json& f, size_t index, const std::string& dir,
                             FrameSpec* spec) {
  const JsonField frame(f, file.path, "frames[" + std::to_string(index) + "]");
  spec->field = frame.field();
  frame.object("an object with file_path and transform_matrix");
  const JsonField fp = frame.member("file_path", "expected the image path");
  spec->c2w = parse_pose_matrix(frame.member("transform_matrix", "expected a 4x4 camera-to-world matrix"));
  return FrameEntry{&fp.value(), checked_relative_path(file, fp.field(), fp.value(), dir)};
}

std::string frame_name(const nlohmann::json& file_path) {
  return std::filesystem::path(file_path.get<std::string>()).lexically_normal().replace_extension().generic_string();
}

}  // namespace pleno
