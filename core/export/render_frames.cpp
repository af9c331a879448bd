#include "core/export/render_frames.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <limits>
#include <set>

#include "core/camera/camera_path_io.h"
#include "core/nerf/probes.h"
#include "core/util/crc32.h"
#include "core/util/error.h"
#include "core/util/file_util.h"
#include "core/image/image_io.h"
#include "core/util/log.h"
#include "core/camera/rays.h"

namespace fs = std::filesystem;
using json = nlohmann::json;

namespace pleno {
namespace {

constexpr int kManifestVersion = 1;
constexpr const char* kManifestName = "render.json";

float srgb_to_linear(float c) {
  c = std::clamp(c, 0.0f, 1.0f);
  return c <= 0.04045f ? c / 12.92f : std::pow((c + 0.055f) / 1.055f, 2.4f);
}

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

bool has_mode(const std::vector<FrameMode>& modes, FrameMode m) {
  return std::find(modes.begin(), modes.end(), m) != modes.end();
}

std::vector<FrameMode> written_modes(const RenderJob& job) {
  if (is_video_path(job.out)) return {FrameMode::kRgb};
  return job.modes;
}

json manifest_of(const NerfModel& model, const RenderJob& job, int frames, bool video_cache) {
  json modes = json::array();
  for (FrameMode m : written_modes(job)) modes.push_back(frame_mode_name(m));
  const std::string path_text = camera_path_to_json(job.path, CameraPathFormat::kPleno).dump();
  const std::vector<float>& params = model.params();
  const uint32_t model_crc = crc32(params.data(), params.size() * sizeof(float));
  return {{"version", kManifestVersion},
          {"width", job.width},
          {"height", job.height},
          {"frames", frames},
          {"fps", job.fps},
          {"spp", job.spp},
          {"modes", modes},
          {"format", video_cache || job.format == FrameFileFormat::kPng ? "png" : "exr"},
          {"half", job.half},
          {"background", {job.background.x(), job.background.y(), job.background.z()}},
          {"depth_scale", job.depth_scale},
          {"path_crc32", crc32(path_text.data(), path_text.size())},
          {"model_crc32", model_crc}};
}

// The first manifest entry that differs, described for the user ("" when equal).
// Settings first (they explain more than a checksum), then the path and the model.
std::string manifest_difference(const json& have, const json& want) {
  for (const char* key : {"version", "width", "height", "frames", "fps", "spp", "modes", "format", "half", "background",
                          "depth_scale", "path_crc32", "model_crc32"}) {
    auto w = want.find(key);
    auto h = have.find(key);
    if (w == want.end()) continue;
    if (h == have.end()) return std::string(key) + " is not recorded";
    if (*h != *w) {
      if (w.key() == "path_crc32") return "the camera path differs";
      if (w.key() == "model_crc32") return "the model differs";
      return std::string(key) + " " + h->dump() + ", not " + w->dump();
    }
  }
  return "";
}

bool is_frame_file(const std::string& name) {
  return name.rfind("frame_", 0) == 0 && (name.size() > 4) &&
         (name.compare(name.size() - 4, 4, ".png") == 0 || name.compare(name.size() - 4, 4, ".exr") == 0);
}

// Prepares the frame folder: checks or writes the manifest; removes old frames on overwrite.
void prepare_folder(const std::string& dir, const json& manifest, bool overwrite, bool restart_if_different) {
  std::error_code ec;
  if (fs::exists(dir, ec) && !fs::is_directory(dir, ec))
    throw_error(dir, "", "exists and is not a folder; expected a folder for the frames (or an .mp4 name)");
  fs::create_directories(dir, ec);
  if (ec) throw_error(dir, "", "cannot create the folder: " + ec.message());
  const std::string mpath = (fs::path(dir) / kManifestName).string();
  int existing = 0;
  for (const auto& e : fs::directory_iterator(dir, ec))
    if (is_frame_file(e.path().filename().string())) ++existing;
  auto remove_frames = [&] {
    for (const auto& e : fs::directory_iterator(dir, ec))
      if (is_frame_file(e.path().filename().string())) fs::remove(e.path(), ec);
  };
  if (overwrite) {
    remove_frames();
  } else if (fs::exists(mpath, ec)) {
    json have;
    try {
      have = json::parse(read_file_text(mpath));
    } catch (const json::exception& e) {
      if (!restart_if_different)
        throw_error(mpath, "", std::string("invalid JSON: ") + e.what() + "; pass --overwrite to start again");
    }
    const std::string diff = manifest_difference(have, manifest);
    if (!diff.empty() && restart_if_different) {
      log_info(dir + ": holds frames of a different render (" + diff + "); starting over");
      remove_frames();
    } else if (!diff.empty()) {
      throw_error(dir, "",
                  "holds frames of a different render (" + diff +
                      "); pass --overwrite to replace them or choose another output");
    }
  } else if (existing > 0 && restart_if_different) {
    remove_frames();
  } else if (existing > 0) {
    throw_error(dir, "",
                std::to_string(existing) +
                    " frame files without a render.json manifest; pass --overwrite to replace them or "
                    "choose another output");
  }
  write_file_atomic(mpath, manifest.dump(2) + "\n");
}

bool frame_complete(const std::string& dir, int index, const std::vector<FrameMode>& modes, FrameFileFormat format) {
  std::error_code ec;
  for (FrameMode m : modes) {
    const std::string f = frame_file(dir, index, m, format);
    if (!fs::is_regular_file(f, ec) || fs::file_size(f, ec) == 0) return false;
  }
  return true;
}

void write_frame_files(const std::string& dir, int index, const Frame& f, const RenderJob& job,
                       const std::vector<FrameMode>& modes, FrameFileFormat format) {
  const size_t n = size_t(f.width) * f.height;
  if (format == FrameFileFormat::kExr) {
    ExrImage exr;
    exr.width = f.width;
    exr.height = f.height;
    auto add = [&](const char* name, std::vector<float> plane) {
      exr.names.push_back(name);
      exr.planes.push_back(std::move(plane));
    };
    for (int c = 0; c < 3; ++c) {
      std::vector<float> plane(n);
      for (size_t p = 0; p < n; ++p) {
        const float a = f.alpha[p];
        // Premultiplied linear colour from the premultiplied sRGB render.
        plane[p] = a > 0 ? srgb_to_linear(f.rgb[p * 3 + size_t(c)] / a) * a : 0.0f;
      }
      add(c == 0 ? "R" : c == 1 ? "G" : "B", std::move(plane));
    }
    add("A", f.alpha);
    add("Z", f.depth);
    if (!f.normals.empty()) {
      for (int c = 0; c < 3; ++c) {
        std::vector<float> plane(n);
        for (size_t p = 0; p < n; ++p) plane[p] = f.normals[p * 3 + size_t(c)];
        add(c == 0 ? "N.X" : c == 1 ? "N.Y" : "N.Z", std::move(plane));
      }
    }
    write_exr(frame_file(dir, index, FrameMode::kRgb, format), exr, job.half);
    return;
  }
  for (FrameMode m : modes) {
    const std::string file = frame_file(dir, index, m, format);
    switch (m) {
      case FrameMode::kRgb:
        write_png(file, to_u8(f.composited(job.background)));
        break;
      case FrameMode::kDepth: {
        ImageU16 img(f.width, f.height, 1);
        for (size_t p = 0; p < n; ++p) {
          const double d = f.depth[p];
          img.data[p] = std::isfinite(d) ? uint16_t(std::clamp(std::lround(d * job.depth_scale), 0L, 65535L)) : 0;
        }
        write_png(file, img);
        break;
      }
      case FrameMode::kOpacity: {
        ImageF img(f.width, f.height, 1);
        for (size_t p = 0; p < n; ++p) img.data[p] = f.alpha[p];
        write_png(file, to_u8(img));
        break;
      }
      case FrameMode::kNormals: {
        ImageF img(f.width, f.height, 3);
        for (size_t p = 0; p < n * 3; ++p) img.data[p] = f.normals[p] * 0.5f + 0.5f;
        for (size_t p = 0; p < n; ++p)
          if (f.normals[p * 3] == 0 && f.normals[p * 3 + 1] == 0 && f.normals[p * 3 + 2] == 0)
            for (int c = 0; c < 3; ++c) img.data[p * 3 + size_t(c)] = 0.0f;
        write_png(file, to_u8(img));
        break;
      }
    }
  }
}

}  // namespace

std::vector<FrameMode> parse_frame_modes(const std::string& list) {
  std::vector<FrameMode> out;
  size_t begin = 0;
  while (begin <= list.size()) {
    size_t end = list.find(',', begin);
    if (end == std::string::npos) end = list.size();
    std::string name = list.substr(begin, end - begin);
    while (!name.empty() && name.front() == ' ') name.erase(name.begin());
    while (!name.empty() && name.back() == ' ') name.pop_back();
    FrameMode m;
    if (name == "rgb")
      m = FrameMode::kRgb;
    else if (name == "depth")
      m = FrameMode::kDepth;
    else if (name == "opacity" || name == "alpha")
      m = FrameMode::kOpacity;
    else if (name == "normals" || name == "normal")
      m = FrameMode::kNormals;
    else
      throw Error("modes: unknown mode \"" + name +
                  "\"; expected a comma-separated list of rgb, depth, opacity, normals");
    if (has_mode(out, m)) throw Error("modes: \"" + name + "\" is listed twice");
    out.push_back(m);
    begin = end + 1;
  }
  return out;
}

const char* frame_mode_name(FrameMode mode) {
  switch (mode) {
    case FrameMode::kRgb:
      return "rgb";
    case FrameMode::kDepth:
      return "depth";
    case FrameMode::kOpacity:
      return "opacity";
    case FrameMode::kNormals:
      return "normals";
  }
  return "?";
}

std::vector<Eigen::Vector2d> subpixel_offsets(int spp) {
  std::vector<Eigen::Vector2d> out;
  if (spp <= 1) return {Eigen::Vector2d(0, 0)};
  const int m = int(std::lround(std::sqrt(double(spp))));
  if (m * m == spp) {
    // A square count: the centres of an m x m grid of sub-pixels.
    for (int j = 0; j < m; ++j)
      for (int i = 0; i < m; ++i) out.emplace_back((i + 0.5) / m - 0.5, (j + 0.5) / m - 0.5);
    return out;
  }
  // Otherwise the R2 sequence (Roberts; the plastic constant's powers give a low-discrepancy 2D
  // pattern), moved so its mean is the pixel centre: an uncentred set would shift the picture.
  const double g = 1.32471795724474602596;
  const double a1 = 1.0 / g, a2 = 1.0 / (g * g);
  Eigen::Vector2d mean(0, 0);
  for (int k = 0; k < spp; ++k) {
    out.emplace_back(std::fmod(0.5 + a1 * k, 1.0) - 0.5, std::fmod(0.5 + a2 * k, 1.0) - 0.5);
    mean += out.back() / spp;
  }
  for (Eigen::Vector2d& o : out) o = (o - mean).cwiseMax(-0.5).cwiseMin(0.4999999);
  return out;
}

ImageF Frame::composited(const Eigen::Vector3f& bg) const {
  ImageF img(width, height, 3);
  const size_t n = size_t(width) * height;
  for (size_t p = 0; p < n; ++p) {
    const float rest = std::max(0.0f, 1.0f - alpha[p]);
    for (int c = 0; c < 3; ++c) img.data[p * 3 + size_t(c)] = rgb[p * 3 + size_t(c)] + rest * bg[c];
  }
  return img;
}

Frame render_frame(const NerfModel& model, const Intrinsics& intr, const Pose& c2w, const FrameOptions& o) {
  Frame f;
  const int w = intr.width, h = intr.height;
  const size_t n = size_t(w) * h;
  std::vector<double> rgb(n * 3, 0.0), alpha(n, 0.0), dnum(n, 0.0), dden(n, 0.0);
  RenderOptions ro = o.render;
  ro.background = Eigen::Vector3f::Zero();
  const std::vector<Eigen::Vector2d> offsets = subpixel_offsets(o.spp);
  for (const Eigen::Vector2d& off : offsets) {
    if (o.cancel && o.cancel->load()) return Frame{};
    Intrinsics k = intr;
    // Pixel i's ray then passes through i + 0.5 + off in the unshifted camera.
    k.cx -= off.x();
    k.cy -= off.y();
    const RenderedImage r = model.render(k, c2w, ro);
    for (size_t p = 0; p < n; ++p) {
      for (int c = 0; c < 3; ++c) rgb[p * 3 + size_t(c)] += r.rgb.data[p * 3 + size_t(c)];
      const double a = r.opacity[p];
      alpha[p] += a;
      if (a > 0 && std::isfinite(r.depth[p])) {
        dnum[p] += a * r.depth[p];
        dden[p] += a;
      }
    }
  }
  const double inv = 1.0 / double(offsets.size());
  f.width = w;
  f.height = h;
  f.rgb.resize(n * 3);
  f.alpha.resize(n);
  f.depth.resize(n);
  for (size_t p = 0; p < n; ++p) {
    for (int c = 0; c < 3; ++c) f.rgb[p * 3 + size_t(c)] = float(rgb[p * 3 + size_t(c)] * inv);
    f.alpha[p] = float(std::min(1.0, alpha[p] * inv));
    f.depth[p] = dden[p] > 0 ? float(dnum[p] / dden[p]) : std::numeric_limits<float>::infinity();
  }
  if (o.normals) {
    // The viewer's rule (core/nerf/probes.h), so both show the same normals.
    f.normals.assign(n * 3, 0.0f);
    pixel_normals(model, intr, c2w, 0, f.height, f.alpha.data(), 1, f.depth.data(), 1, f.normals.data());
  }
  return f;
}

bool is_video_path(const std::string& out) {
  if (out.size() < 4) return false;
  std::string ext = out.substr(out.size() - 4);
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return char(std::tolower(c)); });
  return ext == ".mp4";
}

std::string video_cache_dir(const std::string& video) {
  return video + ".frames";
}

std::string frame_file(const std::string& dir, int index, FrameMode mode, FrameFileFormat format) {
  const std::string stem = (fs::path(dir) / strprintf("frame_%05d", index)).string();
  if (format == FrameFileFormat::kExr) return stem + ".exr";
  if (mode == FrameMode::kRgb) return stem + ".png";
  return stem + "_" + frame_mode_name(mode) + ".png";
}

void validate_render_job(const RenderJob& job) {
  if (job.out.empty()) throw Error("render: no output given (a folder, or a file ending in .mp4)");
  if (job.width < 1 || job.height < 1 || job.width > 16384 || job.height > 16384)
    throw Error(strprintf("render: width and height must be in [1, 16384], got %d x %d", job.width, job.height));
  if (!(job.fps > 0 && job.fps <= 1000)) throw Error(strprintf("render: fps must be in (0, 1000], got %g", job.fps));
  if (job.spp < 1 || job.spp > 4096) throw Error(strprintf("render: spp must be in [1, 4096], got %d", job.spp));
  if (job.frames < 0 || job.frames > 1000000)
    throw Error(strprintf("render: frames must be in [0, 1e6], got %d", job.frames));
  if (job.modes.empty()) throw Error("render: no modes given (expected some of rgb, depth, opacity, normals)");
  if (!(job.depth_scale > 0)) throw Error("render: depth scale must be positive");
  if (is_video_path(job.out)) {
    for (FrameMode m : job.modes)
      if (m != FrameMode::kRgb)
        throw Error(job.out + ": a video holds the rgb mode only; render " + frame_mode_name(m) +
                    " into a folder of frames (--format png or exr)");
  }
  validate_camera_path(job.path, "camera path");
}

RenderResult run_render_job(const NerfModel& model, const RenderJob& job,
                            const std::function<void(const RenderProgress&)>& progress,
                            const std::atomic<bool>* cancel) {
  validate_render_job(job);
  const auto t_start = std::chrono::steady_clock::now();
  const bool video = is_video_path(job.out);
  const std::string dir = video ? video_cache_dir(job.out) : job.out;
  const FrameFileFormat format = video ? FrameFileFormat::kPng : job.format;
  const std::vector<FrameMode> modes = written_modes(job);
  const int total = job.frames > 0 ? job.frames : path_frame_count(job.path, job.fps);
  prepare_folder(dir, manifest_of(model, job, total, video), job.overwrite, job.restart_if_different);

  const PathSpline spline(job.path);
  FrameOptions fo;
  fo.spp = job.spp;
  fo.normals = has_mode(modes, FrameMode::kNormals);
  fo.cancel = cancel;
  RenderResult res;
  res.total = total;
  res.output = video ? job.out : dir;
  RenderProgress pr;
  pr.total = total;
  for (int i = 0; i < total; ++i) {
    if (cancel && cancel->load()) {
      res.cancelled = true;
      break;
    }
    if (frame_complete(dir, i, modes, format)) {
      ++res.skipped;
    } else {
      const CameraSample cam = spline.at(path_frame_time(job.path, i, total));
      const auto t0 = std::chrono::steady_clock::now();
      const Frame f = render_frame(model, cam.intrinsics(job.width, job.height), cam.c2w, fo);
      if (f.width == 0) {
        res.cancelled = true;
        break;
      }
      res.render_seconds += seconds_since(t0);
      write_frame_files(dir, i, f, job, modes, format);
      ++res.rendered;
    }
    pr.done = i + 1;
    pr.skipped = res.skipped;
    pr.seconds = seconds_since(t_start);
    pr.seconds_per_frame = res.rendered > 0 ? (pr.seconds) / res.rendered : 0.0;
    if (progress) progress(pr);
  }
  if (res.skipped > 0)
    log_info(
        strprintf("%s: resumed: %d of %d frames were already written, skipped them", dir.c_str(), res.skipped, total));
  if (video && !res.cancelled) {
    pr.encoding = true;
    if (progress) progress(pr);
    VideoOptions vo = job.video;
    vo.fps = job.fps;
    VideoWriter writer(job.out, job.width, job.height, vo);
    for (int i = 0; i < total; ++i) {
      if (cancel && cancel->load()) {
        writer.abort();
        res.cancelled = true;
        break;
      }
      const std::string file = frame_file(dir, i, FrameMode::kRgb, FrameFileFormat::kPng);
      ImageU8 img = read_image_u8(file);
      if (img.width != job.width || img.height != job.height)
        throw_error(
            file, "",
            strprintf("is %d x %d, expected %d x %d; pass --overwrite", img.width, img.height, job.width, job.height));
      if (img.channels != 3) {
        ImageU8 rgb(img.width, img.height, 3);
        for (size_t p = 0; p < img.pixel_count(); ++p)
          for (int c = 0; c < 3; ++c)
            rgb.data[p * 3 + size_t(c)] = img.data[p * size_t(img.channels) + size_t(std::min(c, img.channels - 1))];
        img = std::move(rgb);
      }
      writer.write_frame(img.data.data());
    }
    if (!res.cancelled) {
      writer.finish();
      if (!job.keep_frames) {
        std::error_code ec;
        fs::remove_all(dir, ec);
      }
    }
  }
  res.seconds = seconds_since(t_start);
  return res;
}

}  // namespace pleno
