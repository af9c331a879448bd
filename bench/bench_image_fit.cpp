// Full image-fit training iterations (encoding + MLP forward/backward + loss + Adam) at the
// exercise configuration: a 128x103 image (starry_night.jpg at width 128; a generated image of
// that size unless PLENO_IMAGE names a file), L = 6, MLP 128 wide, full batch. Also 2 hidden
// layers, no encoding, and the hash grid on a 1280x1028 image with its default 2^16-pixel batches.
// Each in fp32 and bf16 MLP products (the _bf16 runs; fp32 where the CPU lacks avx512_bf16).
// Counters: iters/s, s_per_10k (projected seconds for 10,000 iterations), s_per_10k_cpu (the same
// from this process's CPU time / threads: what a run with the cores to itself would take, for a
// shared machine), MLP GFLOP/s.
#include <benchmark/benchmark.h>

#include <cmath>
#include <cstdlib>
#include <ctime>

#include "core/study/image_fit.h"
#include "core/image/image_io.h"
#include "core/util/thread_pool.h"

namespace {

using namespace pleno;

double process_cpu_seconds() {
  timespec ts;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

ImageF make_target(int w, int h) {
  if (const char* path = std::getenv("PLENO_IMAGE")) {
    float s = 1;
    ImageF img = rgb_target_for_fit(read_image(path), &s);
    ImageF r = resize(img, w, h);
    for (float& v : r.data) v = std::min(1.0f, std::max(0.0f, v));
    return r;
  }
  ImageF img(w, h, 3);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      for (int c = 0; c < 3; ++c)
        img.at(x, y, c) = 0.5f + 0.4f * std::sin(0.37f * x * (c + 1) + 0.23f * y + std::sin(0.05f * x * y));
  return img;
}

void bm_fit(benchmark::State& state, FitEncoding enc, int layers, int width, int height, Precision precision) {
  ImageFitConfig c;
  c.encoding = enc;
  c.layers = layers;
  c.precision = precision;
  ImageFitter fit(make_target(width, height), c);
  fit.step();  // first step allocates and faults in the buffers
  const double t0 = fit.train_seconds();
  const int64_t it0 = fit.iteration();
  const double cpu0 = process_cpu_seconds();
  for (auto _ : state) fit.step();
  const double cpu = process_cpu_seconds() - cpu0;
  const double s = fit.train_seconds() - t0;
  const double iters = double(fit.iteration() - it0);
  const int64_t pixels = fit.config().batch > 0 ? fit.config().batch : int64_t(width) * height;
  state.counters["iters/s"] = iters / s;
  state.counters["s_per_10k"] = 1e4 * s / iters;
  state.counters["s_per_10k_cpu"] = 1e4 * cpu / ThreadPool::global().size() / iters;
  state.counters["MLP_GFLOP/s"] = iters * pixels * fit.flops_per_pixel_step() * 1e-9 / s;
  state.SetLabel(std::string(fit_encoding_name(enc)) + " " + std::to_string(width) + "x" + std::to_string(height) +
                 " MLP " + std::to_string(fit.config().layers) + "x" + std::to_string(fit.config().hidden) + " " +
                 precision_name(fit.mlp_precision()));
}

}  // namespace

#define PLENO_FIT_BENCH(name, enc, layers, w, h, min_time)                                                        \
  BENCHMARK_CAPTURE(bm_fit, name, enc, layers, w, h, Precision::kFp32)->Unit(benchmark::kMillisecond)->MinTime(min_time); \
  BENCHMARK_CAPTURE(bm_fit, name##_bf16, enc, layers, w, h, Precision::kBf16)->Unit(benchmark::kMillisecond)->MinTime(min_time)

PLENO_FIT_BENCH(exercise_pe_3x128, FitEncoding::kFrequency, 3, 128, 103, 3);
PLENO_FIT_BENCH(pe_2x128, FitEncoding::kFrequency, 2, 128, 103, 3);
PLENO_FIT_BENCH(none_3x128, FitEncoding::kNone, 3, 128, 103, 3);
PLENO_FIT_BENCH(hash_2x64_full_image, FitEncoding::kHashGrid, -1, 1280, 1028, 5);

int main(int argc, char** argv) {
  if (const char* t = std::getenv("PLENO_THREADS")) ThreadPool::set_global_threads(std::atoi(t));
  benchmark::Initialize(&argc, argv);
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
