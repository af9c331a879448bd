#include "core/data/dataset_blender.h"

#include <algorithm>
#include <cmath>
#include <exception>
#include <filesystem>
#include <limits>
#include <nlohmann/json.hpp>
#include <numbers>
#include <optional>

#include "core/data/dataset_common.h"
#include "core/util/error.h"
#include "core/util/file_util.h"
#include "core/image/image_io.h"
#include "core/image/metrics.h"
#include "core/util/log.h"
#include "core/util/thread_pool.h"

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

struct SplitSpec {
  JsonFile file;
  std::vector<FrameSpec> frames;
};

// Everything but the pixels: JSON, transforms, paths (checked to exist).
SplitSpec parse_split(const std::string& dir, const std::string& split, const DatasetOptions& options) {
  SplitSpec out{read_json(transforms_path(dir, split)), {}};
  const JsonFile& file = out.file;
  const json& frames = frames_array(file);
  std::vector<FrameSpec>& specs = out.frames;
  specs.resize(frames.size());
  for (size_t i = 0; i < frames.size(); ++i) {
    const json& f = frames[i];
    FrameSpec& s = specs[i];
    const FrameEntry entry = parse_frame_entry(file, f, i, dir, &s);
    s.image_path = find_image(file.path, s.field + ".file_path", entry.path);
    s.name = frame_name(*entry.file_path);
    auto dp = f.find("depth_file_path");
    if (dp != f.end() && options.load_depth) {
      const fs::path d = checked_relative_path(file, s.field + ".depth_file_path", *dp, dir);
      std::error_code ec;
      if (!fs::is_regular_file(d, ec))
        throw_error(file.path, s.field + ".depth_file_path", "depth file not found: " + d.string());
      s.depth_path = d.string();
    }
  }
  return out;
}

std::vector<View> load_split(const SplitSpec& split, const DatasetOptions& options) {
  const JsonFile& file = split.file;
  const json& frames = file.doc.at("frames");
  const std::vector<FrameSpec>& specs = split.frames;

  // Decoding dominates; frames are independent. Errors are kept per frame and the first by frame
  // order is reported, so the message does not depend on thread timing.
  std::vector<View> views(frames.size());
  parallel_for_each_index(int64_t(frames.size()), [&](int64_t i) {
    View& v = views[i];
    v.name = specs[i].name;
    v.c2w = specs[i].c2w;
    load_pixels(specs[i], options.load_depth, &v);
    const int w = v.image_u8.empty() ? v.image_f.width : v.image_u8.width;
    const int h = v.image_u8.empty() ? v.image_f.height : v.image_u8.height;
    v.intrinsics = frame_intrinsics(file, frames[i], specs[i].field, specs[i].image_path, w, h);
  });

  // One size per split, except for frames that declare their own "w" and "h" (their intrinsics
  // are their own, as write_blender_dataset writes views of different sizes).
  auto own_size = [&](size_t i) { return frames[i].contains("w") && frames[i].contains("h"); };
  size_t ref = 0;
  while (ref < views.size() && own_size(ref)) ++ref;
  for (size_t i = ref + 1; i < views.size(); ++i)
    if (!own_size(i) && (views[i].width() != views[ref].width() || views[i].height() != views[ref].height()))
      throw_error(specs[i].image_path, "size",
                  strprintf("image is %dx%d but %s, the first frame of %s, is %dx%d; expected one size per split "
                            "(or per-frame w and h keys)",
                            views[i].width(), views[i].height(), specs[ref].image_path.c_str(), file.path.c_str(),
                            views[ref].width(), views[ref].height()));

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

size_t write_photo_capture(const Dataset& dataset, const std::string& dir) {
  std::vector<const View*> views;
  for (const auto* split : {&dataset.train, &dataset.val, &dataset.test})
    for (const View& v : *split) views.push_back(&v);
  if (views.empty()) throw_error(dir, "views", "the dataset has no views to write");
  const Intrinsics& k = views.front()->intrinsics;
  for (const View* v : views) {
    if (v->intrinsics.model != CameraModel::kPinhole || !v->intrinsics.distortion.is_zero() ||
        !same_intrinsics(v->intrinsics, k))
      throw_error(dir, v->name, "expected pinhole views of one size without distortion");
    if (v->image_u8.empty() || (v->channels() != 3 && v->channels() != 4))
      throw_error(dir, v->name, "expected an 8-bit RGB or RGBA image");
  }
  std::error_code ec;
  fs::create_directories(fs::path(dir) / "images", ec);
  if (ec) throw_error(dir, "images", "cannot create directory: " + ec.message());
  json frames = json::array();
  std::vector<std::string> names(views.size());
  for (size_t i = 0; i < views.size(); ++i) {
    names[i] = strprintf("images/%04zu.jpg", i + 1);
    frames.push_back({{"file_path", names[i]}, {"transform_matrix", pose_to_json(views[i]->c2w)}});
  }
  std::vector<std::exception_ptr> errors(views.size());
  ThreadPool::global().parallel_for(int64_t(views.size()), [&](int64_t b, int64_t e, int) {
    for (int64_t i = b; i < e; ++i) {
      try {
        write_jpeg((fs::path(dir) / names[i]).string(),
                   to_u8(composite_on(to_float(views[i]->image_u8), 1.0f, 1.0f, 1.0f)), 95);
      } catch (...) {
        errors[i] = std::current_exception();
      }
    }
  });
  for (const auto& e : errors)
    if (e) std::rethrow_exception(e);
  const json doc = {{"w", k.width}, {"h", k.height}, {"fl_x", k.fx}, {"fl_y", k.fy}, {"cx", k.cx}, {"cy", k.cy},
                    {"camera_angle_x", 2 * std::atan(0.5 * k.width / k.fx)}, {"frames", frames}};
  write_file_atomic((fs::path(dir) / "reference_transforms.json").string(), doc.dump(2) + "\n");
  return views.size();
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
  ds.background = options.background;
  // All JSON first, then every header against the memory budget, then the pixels.
  std::optional<SplitSpec> parsed[3];
  std::vector<FrameSpec> all;
  for (int s = 0; s < 3; ++s) {
    if (s > 0 && !fs::is_regular_file(transforms_path(dir, kSplits[s]), ec)) continue;
    parsed[s] = parse_split(dir, kSplits[s], options);
    all.insert(all.end(), parsed[s]->frames.begin(), parsed[s]->frames.end());
  }
  probe_frames(dir, all, options);
  size_t next = 0;
  for (auto& p : parsed)
    if (p)
      for (FrameSpec& f : p->frames) f.info = all[next++].info;
  std::vector<View>* splits[3] = {&ds.train, &ds.val, &ds.test};
  for (int s = 0; s < 3; ++s)
    if (parsed[s]) *splits[s] = load_split(*parsed[s], options);
  if (ds.test.empty()) log_warn(dir + ": no transforms_test.json; the dataset has no test views");
  return ds;
}

}  // namespace pleno
