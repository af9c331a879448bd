#include "core/data/import_frames.h"

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <functional>
#include <set>

#include "core/data/process_runner.h"
#include "core/image/image_io.h"
#include "core/image/video_writer.h"
#include "core/util/error.h"
#include "core/util/file_util.h"
#include "core/util/json.h"
#include "core/util/log.h"

namespace fs = std::filesystem;

namespace pleno {
namespace {

std::string lower_extension(const std::string& name) {
  std::string ext = fs::path(name).extension().string();
  for (char& c : ext) c = char(std::tolower(static_cast<unsigned char>(c)));
  return ext;
}

template <class Luma>
double laplacian_variance_impl(int w, int h, const Luma& luma) {
  if (w < 3 || h < 3) return 0.0;
  // One row of luma at a time (three rows live), sums in double.
  std::vector<float> rows[3];
  for (auto& r : rows) r.resize(size_t(w));
  auto fill = [&](std::vector<float>& r, int y) {
    for (int x = 0; x < w; ++x) r[size_t(x)] = luma(x, y);
  };
  fill(rows[0], 0);
  fill(rows[1], 1);
  double sum = 0, sum2 = 0;
  for (int y = 1; y + 1 < h; ++y) {
    std::vector<float>& up = rows[(y - 1) % 3];
    std::vector<float>& mid = rows[y % 3];
    std::vector<float>& down = rows[(y + 1) % 3];
    fill(down, y + 1);
    double rs = 0, rs2 = 0;
    for (int x = 1; x + 1 < w; ++x) {
      const double l = double(up[size_t(x)]) + down[size_t(x)] + mid[size_t(x) - 1] + mid[size_t(x) + 1] -
                       4.0 * mid[size_t(x)];
      rs += l;
      rs2 += l * l;
    }
    sum += rs;
    sum2 += rs2;
  }
  const double n = double(w - 2) * double(h - 2);
  const double mean = sum / n;
  return std::max(0.0, sum2 / n - mean * mean);
}

inline float luma601(const uint8_t* p) { return 0.299f * p[0] + 0.587f * p[1] + 0.114f * p[2]; }

ImageU8 box_downscale(const ImageU8& src, int f) {
  if (f <= 1) return src;
  const int w = src.width / f, h = src.height / f, c = src.channels;
  ImageU8 out(std::max(1, w), std::max(1, h), c);
  const double inv = 1.0 / (double(f) * f);
  for (int y = 0; y < out.height; ++y)
    for (int x = 0; x < out.width; ++x)
      for (int ch = 0; ch < c; ++ch) {
        double s = 0;
        for (int dy = 0; dy < f; ++dy)
          for (int dx = 0; dx < f; ++dx) s += src.at(std::min(x * f + dx, src.width - 1), std::min(y * f + dy, src.height - 1), ch);
        out.at(x, y, ch) = uint8_t(std::lround(s * inv));
      }
  return out;
}

void write_image_atomic(const std::string& path, const ImageU8& img, bool jpeg) {
  const std::string tmp = temp_path_for(path);
  try {
    if (jpeg)
      write_jpeg(tmp, img, 95);
    else
      write_png(tmp, img);
    commit_temp_file(tmp, path);
  } catch (...) {
    std::error_code ec;
    fs::remove(tmp, ec);
    throw;
  }
}

bool cancelled(const FrameProgress& p) { return p.cancel && p.cancel->load(); }

void report(const FrameProgress& p, double f, const std::string& text) {
  if (p.report) p.report(f, text);
}

std::string require_program(const std::string& program, const std::string& for_what) {
  const std::string path = find_program(program);
  if (path.empty())
    throw_error(for_what, "",
                program + " not found on PATH: install it (apt-get install ffmpeg, or third_party/install_deps.sh)");
  return path;
}

// Frame rate "30000/1001" -> 29.97; 0 when unparsable.
double parse_rate(const std::string& r) {
  const size_t slash = r.find('/');
  char* end = nullptr;
  const double num = std::strtod(r.c_str(), &end);
  if (slash == std::string::npos) return std::isfinite(num) ? num : 0.0;
  const double den = std::strtod(r.c_str() + slash + 1, &end);
  return den > 0 && std::isfinite(num) ? num / den : 0.0;
}

}  // namespace

double laplacian_variance(const ImageU8& image) {
  const int c = image.channels;
  if (c <= 0) return 0.0;
  return laplacian_variance_impl(image.width, image.height, [&](int x, int y) -> float {
    const uint8_t* p = image.pixel(x, y);
    return c >= 3 ? luma601(p) : float(p[0]);
  });
}

double laplacian_variance_rgb24(const uint8_t* rgb, int width, int height) {
  return laplacian_variance_impl(width, height,
                                 [&](int x, int y) { return luma601(rgb + (size_t(y) * width + x) * 3); });
}

std::vector<int64_t> sharpest_per_window(const std::vector<double>& sharpness, int64_t windows) {
  const int64_t n = int64_t(sharpness.size());
  std::vector<int64_t> picks;
  if (n == 0 || windows <= 0) return picks;
  windows = std::min(windows, n);
  for (int64_t w = 0; w < windows; ++w) {
    const int64_t begin = w * n / windows, end = (w + 1) * n / windows;
    int64_t best = begin;
    for (int64_t i = begin + 1; i < end; ++i)
      if (sharpness[size_t(i)] > sharpness[size_t(best)]) best = i;
    picks.push_back(best);
  }
  return picks;
}

bool is_image_file_name(const std::string& name) {
  const std::string e = lower_extension(name);
  return e == ".jpg" || e == ".jpeg" || e == ".png";
}

bool is_video_file_name(const std::string& name) {
  const std::string e = lower_extension(name);
  static const std::set<std::string> kVideo = {".mp4", ".mov", ".m4v", ".avi", ".mkv", ".webm", ".mts", ".3gp", ".mpg", ".mpeg"};
  return kVideo.count(e) > 0;
}

std::vector<std::string> list_photos(const std::string& folder) {
  std::error_code ec;
  if (!fs::is_directory(folder, ec)) throw_error(folder, "", "not a folder of photos");
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(folder, ec))
    if (e.is_regular_file() && is_image_file_name(e.path().filename().string()))
      names.push_back(e.path().filename().string());
  if (ec) throw_error(folder, "", "cannot list the folder: " + ec.message());
  if (names.empty())
    throw_error(folder, "",
                "no photos found (expected *.jpg, *.jpeg or *.png files directly in the folder; subfolders are not "
                "searched)");
  std::sort(names.begin(), names.end());
  std::map<std::string, std::string> lower;
  for (const std::string& n : names) {
    std::string l = n;
    for (char& c : l) c = char(std::tolower(static_cast<unsigned char>(c)));
    if (!lower.emplace(l, n).second)
      throw_error(folder, n, "differs from \"" + lower[l] + "\" only in case; rename one of them");
  }
  return names;
}

std::vector<ImportedImage> import_photos(const std::string& folder, const std::string& out_images, int downscale,
                                         const FrameProgress& progress) {
  if (downscale < 1) throw_error("", "--downscale", "expected an integer factor >= 1");
  const std::vector<std::string> names = list_photos(folder);
  fs::create_directories(out_images);
  std::vector<ImportedImage> out;
  for (size_t i = 0; i < names.size(); ++i) {
    if (cancelled(progress)) throw_error(folder, "", "import cancelled");
    const std::string src = (fs::path(folder) / names[i]).string();
    const ImageInfo info = probe_image(src);  // names the file when it is not a readable image
    if (info.format != ImageFormat::kJpeg && info.format != ImageFormat::kPng)
      throw_error(src, "", "expected a JPEG or PNG photo");
    const std::string dst = (fs::path(out_images) / names[i]).string();
    if (downscale == 1) {
      const std::vector<uint8_t> bytes = read_file_bytes(src);
      write_file_atomic(dst, bytes.data(), bytes.size());
    } else {
      const ImageU8 img = read_image_u8(src);
      if (img.width < downscale || img.height < downscale)
        throw_error(src, "", strprintf("%d x %d pixels cannot be downscaled by %d", img.width, img.height, downscale));
      write_image_atomic(dst, box_downscale(img, downscale), info.format == ImageFormat::kJpeg);
    }
    out.push_back({names[i], src, -1.0});
    report(progress, double(i + 1) / double(names.size()), strprintf("%zu/%zu photos", i + 1, names.size()));
  }
  return out;
}

std::vector<ImportedImage> import_video(const std::string& video, const std::string& out_images, int frames,
                                        int downscale, const std::string& log_path, const FrameProgress& progress) {
  if (frames < 1) throw_error("", "--frames", "expected at least 1 frame");
  if (downscale < 1) throw_error("", "--downscale", "expected an integer factor >= 1");
  std::error_code ec;
  if (!fs::is_regular_file(video, ec)) throw_error(video, "", "no such video file");
  const std::string ffprobe = require_program("ffprobe", video);
  const std::string ffmpeg = require_program("ffmpeg", video);

  // 1. Size and frame count.
  std::string probe_out;
  ProcessOptions po;
  po.on_line = [&](const std::string& l) { probe_out += l + "\n"; };
  po.cancel = progress.cancel;
  const ProcessResult pr = run_process({ffprobe, "-v", "error", "-select_streams", "v:0", "-show_entries",
                                        "stream=width,height,nb_frames,r_frame_rate,duration:format=duration",
                                        "-of", "json", video},
                                       po);
  if (!pr.ok())
    throw_error(video, "", "ffprobe cannot read it as a video (" + pr.how + "): " + pr.tail.substr(0, 400));
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(probe_out);
  } catch (const std::exception&) {
    throw_error(video, "", "ffprobe printed no readable description of the video");
  }
  if (!j.contains("streams") || !j["streams"].is_array() || j["streams"].empty())
    throw_error(video, "", "no video stream (ffprobe found none; is it an audio file or not a video?)");
  const auto& s = j["streams"][0];
  auto num = [&](const nlohmann::json& o, const char* key) -> double {
    if (!o.contains(key)) return 0;
    if (o[key].is_number()) return o[key].get<double>();
    if (o[key].is_string()) return std::atof(o[key].get<std::string>().c_str());
    return 0;
  };
  const int w = int(num(s, "width")), h = int(num(s, "height"));
  if (w < 3 || h < 3 || w > 16384 || h > 16384)
    throw_error(video, "", strprintf("unusable video size %d x %d", w, h));
  int64_t count = int64_t(num(s, "nb_frames"));
  if (count <= 0) {
    double dur = num(s, "duration");
    if (dur <= 0 && j.contains("format")) dur = num(j["format"], "duration");
    const double rate = s.contains("r_frame_rate") && s["r_frame_rate"].is_string()
                            ? parse_rate(s["r_frame_rate"].get<std::string>())
                            : 0.0;
    count = int64_t(std::llround(dur * rate));
  }
  if (count <= 0) count = 0;  // unknown: keep every frame's score and decide at the end

  // 2. Decode every frame once; keep the sharpest of the current window in memory.
  const size_t frame_bytes = size_t(w) * h * 3;
  std::vector<uint8_t> cur(frame_bytes), best;
  size_t filled = 0;
  int64_t index = 0;
  std::vector<double> scores;
  // With a known count, windows are fixed up front and each winner is written when its window ends.
  const int64_t windows = count > 0 ? std::min<int64_t>(frames, count) : 0;
  int64_t window = 0, best_index = -1;
  double best_score = -1;
  fs::create_directories(out_images);
  std::vector<ImportedImage> out;
  // Unknown count: every frame's score is kept and the video decoded a second time (below).
  auto write_frame = [&](int64_t idx, const std::vector<uint8_t>& rgb, double score) {
    ImageU8 img(w, h, 3);
    std::copy(rgb.begin(), rgb.end(), img.data.begin());
    // JPEG (quality 95), not PNG: a 1080x1920 frame encodes several times faster and is a tenth the size.
    const std::string name = strprintf("frame_%05lld.jpg", (long long)idx);
    write_image_atomic((fs::path(out_images) / name).string(), box_downscale(img, downscale), true);
    out.push_back({name, strprintf("video frame %lld", (long long)idx), score});
  };
  auto window_end = [&](int64_t win) { return (win + 1) * count / windows; };
  std::string error;
  ProcessOptions vo;
  vo.log_path = log_path;
  vo.cancel = progress.cancel;
  // Decodes the video as raw RGB frames into `cur`, calling on_frame() for each whole frame
  // (false stops the decode); `index` counts the frames.
  auto decode = [&](const std::function<bool()>& on_frame) {
    filled = 0;
    index = 0;
    return run_process_reading_stdout(
        {ffmpeg, "-hide_banner", "-nostdin", "-loglevel", "error", "-i", video, "-map", "0:v:0", "-vsync", "0", "-f",
         "rawvideo", "-pix_fmt", "rgb24", "pipe:1"},
        [&](const uint8_t* data, size_t n) {
          while (n > 0) {
            const size_t take = std::min(n, frame_bytes - filled);
            std::copy(data, data + take, cur.begin() + long(filled));
            filled += take;
            data += take;
            n -= take;
            if (filled < frame_bytes) break;
            filled = 0;
            if (!on_frame()) return false;
            ++index;
          }
          return true;
        },
        vo);
  };
  const ProcessResult r = decode([&] {
    const double score = laplacian_variance_rgb24(cur.data(), w, h);
    scores.push_back(score);
    if (count > 0) {
      // Frames past the announced count join the last window.
      if (score > best_score) {
        best_score = score;
        best_index = index;
        best = cur;
      }
      if (index < count && index + 1 == window_end(window) && window + 1 < windows) {
        try {
          write_frame(best_index, best, best_score);
        } catch (const std::exception& e) {
          error = e.what();
          return false;
        }
        ++window;
        best_score = -1;
        best_index = -1;
      }
      report(progress, std::min(1.0, double(index + 1) / double(count)),
             strprintf("frame %lld/%lld decoded, %zu kept", (long long)index + 1, (long long)count, out.size()));
    } else {
      report(progress, -1.0, strprintf("frame %lld decoded", (long long)index + 1));
    }
    return true;
  });
  if (!error.empty()) throw Error(error);
  if (r.cancelled) throw_error(video, "", "import cancelled");
  if (!r.ok()) throw_error(video, "", "ffmpeg cannot decode it (" + r.how + "): " + r.tail.substr(0, 600));
  if (index == 0) throw_error(video, "", "ffmpeg decoded no frames (an empty or unreadable video)");
  if (count > 0) {
    if (best_index >= 0) write_frame(best_index, best, best_score);  // the last window
    return out;
  }
  // Unknown count: now known; pick per window and decode again, keeping only the picks.
  const std::vector<int64_t> picks = sharpest_per_window(scores, frames);
  std::set<int64_t> want(picks.begin(), picks.end());
  const ProcessResult r2 = decode([&] {
    if (want.count(index)) {
      try {
        write_frame(index, cur, scores[size_t(index)]);
      } catch (const std::exception& e) {
        error = e.what();
        return false;
      }
    }
    return true;
  });
  if (!error.empty()) throw Error(error);
  if (!r2.ok()) throw_error(video, "", "ffmpeg cannot decode it (" + r2.how + "): " + r2.tail.substr(0, 600));
  return out;
}

}  // namespace pleno
