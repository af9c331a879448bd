#include "core/data/dataset_io.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <filesystem>
#include <limits>
#include <type_traits>

#include "core/data/builtin_scene.h"
#include "core/data/dataset_blender.h"
#include "core/data/dataset_colmap.h"
#include "core/data/dataset_llff.h"
#include "core/data/dataset_transforms.h"
#include "core/util/error.h"
#include "core/util/log.h"

namespace fs = std::filesystem;

namespace pleno {
namespace {

constexpr const char* kAcceptedForms =
    "expected \"builtin:default[?size=S&views=N&test_views=M&supersample=K&surround=R]\", a Blender / NeRF-synthetic "
    "folder containing transforms_train.json, an instant-ngp or nerfstudio transforms.json (or its folder), "
    "or a COLMAP folder (DIR/sparse/0 or DIR/sparse with cameras and images .bin or .txt, plus DIR/images; or "
    "the sparse model folder itself), or an LLFF folder (DIR/poses_bounds.npy plus DIR/images)";

int parse_int(const std::string& spec, const std::string& key, const std::string& value) {
  int v = 0;
  const char* end = value.data() + value.size();
  auto [ptr, ec] = std::from_chars(value.data(), end, v);
  if (ec != std::errc() || ptr != end) throw_error(spec, key, "expected an integer, got \"" + value + "\"");
  return v;
}

double parse_number(const std::string& spec, const std::string& key, const std::string& value) {
  double v = 0;
  const char* end = value.data() + value.size();
  auto [ptr, ec] = std::from_chars(value.data(), end, v);
  if (ec != std::errc() || ptr != end || !std::isfinite(v))
    throw_error(spec, key, "expected a number, got \"" + value + "\"");
  return v;
}

Dataset load_builtin(const std::string& spec, const DatasetOptions& options) {
  const size_t q = spec.find('?');
  const std::string name = spec.substr(0, q);
  if (name != "builtin:default")
    throw_error(spec, "", "unknown built-in scene \"" + name + "\"; the built-in scenes are: builtin:default");
  BuiltinSceneOptions o;
  if (q != std::string::npos) {
    std::string query = spec.substr(q + 1);
    size_t pos = 0;
    while (pos <= query.size()) {
      size_t amp = query.find('&', pos);
      if (amp == std::string::npos) amp = query.size();
      const std::string item = query.substr(pos, amp - pos);
      pos = amp + 1;
      if (item.empty()) continue;
      const size_t eq = item.find('=');
      if (eq == std::string::npos) throw_error(spec, item, "expected key=value");
      const std::string key = item.substr(0, eq), value = item.substr(eq + 1);
      if (key == "size")
        o.size = parse_int(spec, key, value);
      else if (key == "views")
        o.train_views = parse_int(spec, key, value);
      else if (key == "test_views")
        o.test_views = parse_int(spec, key, value);
      else if (key == "supersample")
        o.supersample = parse_int(spec, key, value);
      else if (key == "surround")
        o.surround = parse_number(spec, key, value);
      else
        throw_error(spec, key, "unknown option; expected size, views, test_views, supersample or surround");
    }
  }
  auto in_range = [&](const char* key, int v, int lo, int hi) {
    if (v < lo || v > hi) throw_error(spec, key, strprintf("expected %d to %d, got %d", lo, hi, v));
  };
  in_range("size", o.size, 1, 1 << 14);
  in_range("views", o.train_views, 1, 100000);
  in_range("test_views", o.test_views, 0, 100000);
  in_range("supersample", o.supersample, 1, 16);
  if (options.downscale < 1)
    throw_error(spec, "downscale", "expected an integer factor >= 1, got " + std::to_string(options.downscale));
  o.size = std::max(1, o.size / options.downscale);
  // RGBA 8-bit + a float depth per pixel, checked before anything is rendered.
  const uint64_t bytes = uint64_t(o.size) * uint64_t(o.size) * 8u * uint64_t(o.train_views + o.test_views);
  if (bytes > options.max_image_bytes)
    throw_error(spec, "size",
                strprintf("%d views of %dx%d need %.2f GiB, over the budget of %.2f GiB (DatasetOptions::max_image_bytes)",
                          o.train_views + o.test_views, o.size, o.size, double(bytes) / double(uint64_t(1) << 30),
                          double(options.max_image_bytes) / double(uint64_t(1) << 30)));
  Dataset ds = make_builtin_scene(o);
  ds.source = spec;
  ds.background = options.background;
  return ds;
}

// Formats are tried in order; the first whose detect() accepts the spec loads it. A folder with
// both transforms_train.json and transforms.json is Blender; one with transforms.json and a COLMAP
// model (as nerfstudio's ns-process-data writes) is read through transforms.json.
struct Loader {
  bool (*detect)(const std::string& spec);
  Dataset (*load)(const std::string& spec, const DatasetOptions& options);
};

const Loader kLoaders[] = {
    {[](const std::string& s) { return s.rfind("builtin:", 0) == 0; }, load_builtin},
    {[](const std::string& s) { return is_blender_dataset(s); }, load_blender_dataset},
    {[](const std::string& s) { return is_transforms_dataset(s); }, load_transforms_dataset},
    {[](const std::string& s) { return is_colmap_dataset(s); }, load_colmap_dataset},
    {[](const std::string& s) { return is_llff_dataset(s); }, load_llff_dataset},
};

template <class T>
void downscale_image(Image<T>& img, int f) {
  const int nw = img.width / f, nh = img.height / f, ch = img.channels;
  const bool has_alpha = ch == 4;
  constexpr double kScale = std::is_same_v<T, uint8_t> ? 255.0 : 1.0;
  Image<T> out(nw, nh, ch);
  for (int y = 0; y < nh; ++y) {
    for (int x = 0; x < nw; ++x) {
      double sum[4] = {0, 0, 0, 0}, weighted[3] = {0, 0, 0};
      for (int dy = 0; dy < f; ++dy) {
        for (int dx = 0; dx < f; ++dx) {
          const T* p = img.pixel(x * f + dx, y * f + dy);
          const double a = has_alpha ? p[3] / kScale : 1.0;
          for (int c = 0; c < ch; ++c) sum[c] += p[c];
          for (int c = 0; c < std::min(ch, 3); ++c) weighted[c] += a * p[c];
        }
      }
      const double n = double(f) * f;
      T* o = out.pixel(x, y);
      const double alpha_sum = has_alpha ? sum[3] / kScale : n;
      for (int c = 0; c < ch; ++c) {
        // Straight alpha: colour is the alpha-weighted mean, so transparent pixels do not bleed in.
        double v = (c < 3 && has_alpha && alpha_sum > 0) ? weighted[c] / alpha_sum : sum[c] / n;
        if constexpr (std::is_same_v<T, uint8_t>)
          o[c] = uint8_t(std::clamp(std::lround(v), 0L, 255L));
        else
          o[c] = T(v);
      }
    }
  }
  img = std::move(out);
}

}  // namespace

void downscale_view(View& view, int f) {
  if (f == 1) return;
  if (f < 1) throw_error(view.name, "downscale", "expected an integer factor >= 1, got " + std::to_string(f));
  const int w = view.width(), h = view.height(), nw = w / f, nh = h / f;
  if (nw < 1 || nh < 1)
    throw_error(view.name, "downscale",
                "factor " + std::to_string(f) + " leaves no pixels of a " + std::to_string(w) + "x" +
                    std::to_string(h) + " image");
  if (!view.image_u8.empty()) downscale_image(view.image_u8, f);
  if (!view.image_f.empty()) downscale_image(view.image_f, f);
  if (!view.depth.empty()) {
    std::vector<float> d(size_t(nw) * nh);
    for (int y = 0; y < nh; ++y)
      for (int x = 0; x < nw; ++x) {
        double sum = 0;
        int n = 0;
        for (int dy = 0; dy < f; ++dy)
          for (int dx = 0; dx < f; ++dx) {
            const float v = view.depth[size_t(y * f + dy) * w + (x * f + dx)];
            if (std::isfinite(v)) sum += v, ++n;
          }
        d[size_t(y) * nw + x] = n > 0 ? float(sum / n) : std::numeric_limits<float>::infinity();
      }
    view.depth = std::move(d);
  }
  // Pixel (i, j) of the result covers source pixels [f i, f i + f): coordinates scale by 1 / f.
  Intrinsics& k = view.intrinsics;
  k.width = nw;
  k.height = nh;
  k.fx /= f;
  k.fy /= f;
  k.cx /= f;
  k.cy /= f;
}

Dataset load_dataset(const std::string& spec, const DatasetOptions& options) {
  if (spec.empty()) throw_error("", "dataset", std::string("empty dataset name; ") + kAcceptedForms);
  auto remember = [&](Dataset ds) {
    ds.options = options;
    return ds;
  };
  for (const Loader& l : kLoaders)
    if (l.detect(spec)) return remember(l.load(spec, options));
  // A path to transforms_train.json itself names its folder.
  const fs::path p(spec);
  if (p.filename() == "transforms_train.json") {
    const std::string dir = p.has_parent_path() ? p.parent_path().string() : std::string(".");
    if (is_blender_dataset(dir)) return remember(load_blender_dataset(dir, options));
  }
  std::error_code ec;
  if (!fs::exists(p, ec)) throw_error(spec, "", std::string("no such file or folder; ") + kAcceptedForms);
  throw_error(spec, "", std::string("unrecognised dataset; ") + kAcceptedForms);
}

nlohmann::json dataset_options_json(const DatasetOptions& o) {
  return {{"downscale", o.downscale},
          {"holdout_every", o.holdout_every},
          {"skip_missing_images", o.skip_missing_images},
          {"aabb_scale", o.aabb_scale}};
}

DatasetOptions dataset_options_from_json(const nlohmann::json& j, const std::string& file) {
  DatasetOptions o;
  if (j.is_null()) return o;
  if (!j.is_object()) throw_error(file, "dataset_options", "expected an object");
  auto integer = [&](const char* key, int lo, int* out) {
    if (!j.contains(key)) return;
    const nlohmann::json& v = j[key];
    if (!v.is_number_integer() || v.get<int64_t>() < lo || v.get<int64_t>() > 1000000)
      throw_error(file, std::string("dataset_options.") + key, "expected an integer >= " + std::to_string(lo));
    *out = v.get<int>();
  };
  integer("downscale", 1, &o.downscale);
  integer("holdout_every", 0, &o.holdout_every);
  if (j.contains("skip_missing_images")) {
    if (!j["skip_missing_images"].is_boolean())
      throw_error(file, "dataset_options.skip_missing_images", "expected true or false");
    o.skip_missing_images = j["skip_missing_images"].get<bool>();
  }
  if (j.contains("aabb_scale")) {
    const nlohmann::json& v = j["aabb_scale"];
    if (!v.is_number() || !(v.get<double>() >= 0) || !std::isfinite(v.get<double>()))
      throw_error(file, "dataset_options.aabb_scale", "expected a number >= 0");
    o.aabb_scale = v.get<double>();
  }
  return o;
}

std::string snapshot_dataset_source(const std::string& source) {
  if (source.empty() || source.rfind("builtin:", 0) == 0) return source;
  std::error_code ec;
  const fs::path abs = fs::absolute(fs::path(source), ec);
  return ec ? source : abs.lexically_normal().string();
}

void record_dataset(const Dataset& data, nlohmann::json* config) {
  (*config)["dataset"] = snapshot_dataset_source(data.source);
  (*config)["dataset_options"] = dataset_options_json(data.options);
}

RecordedDataset recorded_dataset(const nlohmann::json& config, const std::string& file) {
  RecordedDataset r;
  if (!config.is_object() || !config.contains("dataset")) return r;
  if (!config["dataset"].is_string()) throw_error(file, "dataset", "expected the dataset's name as a string");
  r.spec = config["dataset"].get<std::string>();
  r.options = dataset_options_from_json(config.value("dataset_options", nlohmann::json()), file);
  return r;
}

bool same_dataset_source(const std::string& a, const std::string& b) {
  if (a == b) return true;
  if (a.rfind("builtin:", 0) == 0 || b.rfind("builtin:", 0) == 0) return false;
  std::error_code ec;
  return fs::equivalent(fs::path(a), fs::path(b), ec) && !ec;
}

}  // namespace pleno
