#include "tests/fuzz/fuzz_util.h"

#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <limits>
#include <vector>

#include "core/image/image.h"
#include "core/image/image_io.h"
#include "core/util/log.h"

namespace fs = std::filesystem;

namespace pleno::fuzz {
namespace {

fs::path g_scratch;  // the one scratch folder of this process (one target per process)

void remove_scratch() {
  std::error_code ec;
  if (!g_scratch.empty()) fs::remove_all(g_scratch, ec);
}

template <class T>
Image<T> gradient(int w, int h, int c, int max) {
  Image<T> img(w, h, c);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      for (int k = 0; k < c; ++k) img.at(x, y, k) = T((x * 37 + y * 71 + k * 113) % (max + 1));
  return img;
}

}  // namespace

const fs::path& scratch_dir(const std::string& name) {
  if (g_scratch.empty()) {
    std::error_code ec;
    const fs::path base = fs::is_directory("/dev/shm", ec) ? fs::path("/dev/shm") : fs::temp_directory_path();
    g_scratch = base / ("pleno_fuzz_" + name + "_" + std::to_string(::getpid()));
    fs::remove_all(g_scratch, ec);
    fs::create_directories(g_scratch, ec);
    if (ec) {
      std::fprintf(stderr, "fuzz: cannot create %s: %s\n", g_scratch.c_str(), ec.message().c_str());
      std::abort();
    }
    std::atexit(remove_scratch);
  }
  return g_scratch;
}

void write_bytes(const fs::path& path, const uint8_t* data, size_t size) {
  std::error_code ec;
  if (path.has_parent_path()) fs::create_directories(path.parent_path(), ec);
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (size > 0) out.write(reinterpret_cast<const char*>(data), std::streamsize(size));
  out.close();
  if (!out) {
    std::fprintf(stderr, "fuzz: cannot write %s\n", path.c_str());
    std::abort();
  }
}

void remove_file(const fs::path& path) {
  std::error_code ec;
  fs::remove(path, ec);
}

void quiet_logs() { set_log_level(LogLevel::kQuiet); }

void write_fixture_images(const fs::path& dir) {
  const std::string d = dir.string();
  write_png(d + "/r_0.png", gradient<uint8_t>(4, 4, 3, 255));
  write_png(d + "/r_1.png", gradient<uint8_t>(4, 4, 4, 255));
  write_jpeg(d + "/r_2.jpg", gradient<uint8_t>(4, 4, 3, 255));
  ImageF f(4, 4, 3);
  for (size_t i = 0; i < f.data.size(); ++i) f.data[i] = float(i % 7) / 7.0f;
  write_image(d + "/r_3.exr", f);
  write_png(d + "/r_4.png", gradient<uint16_t>(4, 4, 3, 65535));
  write_png(d + "/r_5.png", gradient<uint8_t>(6, 3, 1, 255));
  ExrImage depth;
  depth.width = depth.height = 4;
  depth.names = {"Z"};
  depth.planes = {std::vector<float>(16, 2.5f)};
  depth.planes[0][5] = std::numeric_limits<float>::infinity();  // a miss
  write_exr(d + "/r_0_depth.exr", depth);
  write_png(d + "/train/r_0.png", gradient<uint8_t>(4, 4, 3, 255));
}

void note_outcome(const char* what, const char* message) {
  static const bool verbose = [] {
    const char* v = std::getenv("PLENO_FUZZ_VERBOSE");
    return v && v[0] == '1';
  }();
  if (verbose) std::fprintf(stderr, "fuzz: %s: %s\n", what, message ? message : "ok");
}

void unexpected_exception(const char* what, const char* type, const char* message) {
  std::fprintf(stderr, "fuzz: %s: unexpected %s escaped: %s\n", what, type, message);
  std::abort();
}

}  // namespace pleno::fuzz
