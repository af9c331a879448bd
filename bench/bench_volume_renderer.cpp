// Compositing throughput (samples/s) of the volume renderer, forward and backward, and of the
// samplers that feed it. Samples per ray and early termination are the arguments:
//   bench_volume_renderer --benchmark_filter=Composite
#include <benchmark/benchmark.h>

#include <random>
#include <vector>

#include "core/render/sampler.h"
#include "core/render/volume_renderer.h"

namespace {

using namespace pleno;

struct Data {
  SampleBuffer samples;
  std::vector<float> sigma, rgb, g_rgb, g_o;
};

// n_rays rays of n samples on [2, 6]; density scaled so a ray reaches opacity ~1 - e^-density_scale.
Data make_data(int64_t n_rays, int n, float density_scale) {
  Data d;
  std::vector<RayInterval> iv(size_t(n_rays), RayInterval{2.0f, 6.0f});
  d.samples = sample_stratified(iv, StratifiedOptions{n, true, 1});
  std::mt19937 rng(1);
  std::uniform_real_distribution<float> u(0, 1);
  d.sigma.resize(size_t(d.samples.n_samples()));
  for (auto& s : d.sigma) s = density_scale / 4.0f * 2.0f * u(rng);
  d.rgb.resize(d.sigma.size() * 3);
  for (auto& c : d.rgb) c = u(rng);
  d.g_rgb.assign(size_t(n_rays) * 3, 0.1f);
  d.g_o.assign(size_t(n_rays), 0.05f);
  return d;
}

// Args: samples per ray, optical depth of a full ray, t_stop x 1e6 (0 = no early termination).
void BM_CompositeForward(benchmark::State& st) {
  const int64_t n_rays = 4096;
  Data d = make_data(n_rays, int(st.range(0)), float(st.range(1)));
  CompositeOptions o;
  o.t_stop = float(st.range(2)) * 1e-6f;
  std::vector<float> rgb(static_cast<size_t>(n_rays) * 3), op(static_cast<size_t>(n_rays)),
      depth(static_cast<size_t>(n_rays));
  for (auto _ : st) {
    composite_forward(d.samples.view(), d.sigma.data(), d.rgb.data(), o,
                      CompositeOutputs{rgb.data(), op.data(), depth.data()});
    benchmark::DoNotOptimize(rgb.data());
  }
  st.SetItemsProcessed(st.iterations() * d.samples.n_samples());
  st.counters["samples/s"] =
      benchmark::Counter(double(st.iterations() * d.samples.n_samples()), benchmark::Counter::kIsRate);
}

void BM_CompositeBackward(benchmark::State& st) {
  const int64_t n_rays = 4096;
  Data d = make_data(n_rays, int(st.range(0)), float(st.range(1)));
  CompositeOptions o;
  o.t_stop = float(st.range(2)) * 1e-6f;
  std::vector<float> d_sigma(d.sigma.size()), d_rgb(d.rgb.size());
  // Arg 3: 1 = from the forward's tape (the trainer's way), 0 = recomputing the forward sweep.
  CompositeTape tape;
  if (st.range(3)) {
    std::vector<float> rgb(static_cast<size_t>(n_rays) * 3);
    CompositeOutputs out;
    out.rgb = rgb.data();
    out.tape = &tape;
    composite_forward(d.samples.view(), d.sigma.data(), d.rgb.data(), o, out);
  }
  for (auto _ : st) {
    composite_backward(d.samples.view(), d.sigma.data(), d.rgb.data(), o, d.g_rgb.data(), d.g_o.data(), nullptr,
                       d_sigma.data(), d_rgb.data(), st.range(3) ? &tape : nullptr);
    benchmark::DoNotOptimize(d_sigma.data());
  }
  st.counters["samples/s"] =
      benchmark::Counter(double(st.iterations() * d.samples.n_samples()), benchmark::Counter::kIsRate);
}

void BM_SampleStratified(benchmark::State& st) {
  std::vector<RayInterval> iv(4096, RayInterval{2.0f, 6.0f});
  int64_t n = 0;
  for (auto _ : st) {
    SampleBuffer s = sample_stratified(iv, StratifiedOptions{int(st.range(0)), true, 1});
    n += s.n_samples();
    benchmark::DoNotOptimize(s.t.data());
  }
  st.counters["samples/s"] = benchmark::Counter(double(n), benchmark::Counter::kIsRate);
}

}  // namespace

// Transparent rays (optical depth 0.5: no termination possible) measure the raw per-sample cost;
// opaque rays (depth 20) show what early termination at 1e-4 saves.
BENCHMARK(BM_CompositeForward)
    ->Args({64, 1, 0})
    ->Args({256, 1, 0})
    ->Args({256, 20, 0})
    ->Args({256, 20, 100})
    ->UseRealTime();
// Backward: also 4 samples a ray (a trained lego_half ray holds ~3), with and without the tape.
BENCHMARK(BM_CompositeBackward)
    ->ArgsProduct({{4, 64, 256}, {1, 20}, {100}, {0, 1}})
    ->UseRealTime();
BENCHMARK(BM_SampleStratified)->Arg(64)->Arg(256)->UseRealTime();

BENCHMARK_MAIN();
