// MLP forward / backward / forward+backward throughput at the instant-ngp widths and a wider
// net, fp32 and bf16 products side by side (third argument: 0 = fp32, 1 = bf16), against this
// machine's fp32 FMA peak measured here with a short FMA loop on every thread of the pool (and,
// for scale, the vdpbf16ps peak: in theory 2x, 32 products per instruction against 16 FMAs).
// Counters: points/s, GFLOP/s, peak_frac (= GFLOP/s / measured fp32 peak, for both precisions).
//   bench_mlp [--benchmark_filter=...]   (threads: PLENO_THREADS env, default all cores)
#include <benchmark/benchmark.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <random>
#include <vector>

#include "core/nn/mlp.h"
#include "core/util/thread_pool.h"

#if defined(__x86_64__)
#include <immintrin.h>
#endif

namespace {

using pleno::Mlp;
using pleno::ThreadPool;

double cpu_seconds(clockid_t clock) {
  timespec ts;
  clock_gettime(clock, &ts);
  return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

// The machine is shared: besides wall-clock rates every benchmark also reports FLOPs per
// CPU-second of this process against the FMA loop's FLOPs per CPU-second of one thread
// (cpu_peak_frac), which stays meaningful when other jobs steal the cores.
double g_peak_gflops_per_cpu_second = 0;

// GFLOP/s of independent FMA chains on every pool thread (12 accumulators hide the latency on
// two FMA pipes). Best of a few repetitions.
double measure_fma_peak_gflops() {
  ThreadPool& pool = ThreadPool::global();
  const int64_t iters = 20'000'000;
  double best = 0;
  for (int rep = 0; rep < 3; ++rep) {
    std::vector<float> sink(pool.size() * 16);
    auto t0 = std::chrono::steady_clock::now();
    std::vector<double> thread_cpu(pool.size());
    pool.run_on_all([&](int t) {
      const double c0 = cpu_seconds(CLOCK_THREAD_CPUTIME_ID);
#if defined(__AVX512F__)
      constexpr int kLanes = 16;
      __m512 a[12];
      for (int i = 0; i < 12; ++i) a[i] = _mm512_set1_ps(1.0f + i * 1e-3f);
      const __m512 m = _mm512_set1_ps(0.999999f), c = _mm512_set1_ps(1e-7f);
      for (int64_t k = 0; k < iters / 12; ++k)
#pragma GCC unroll 12
        for (int i = 0; i < 12; ++i) a[i] = _mm512_fmadd_ps(a[i], m, c);
      __m512 s = a[0];
      for (int i = 1; i < 12; ++i) s = _mm512_add_ps(s, a[i]);
      _mm512_storeu_ps(&sink[t * 16], s);
#elif defined(__AVX2__)
      constexpr int kLanes = 8;
      __m256 a[12];
      for (int i = 0; i < 12; ++i) a[i] = _mm256_set1_ps(1.0f + i * 1e-3f);
      const __m256 m = _mm256_set1_ps(0.999999f), c = _mm256_set1_ps(1e-7f);
      for (int64_t k = 0; k < iters / 12; ++k)
#pragma GCC unroll 12
        for (int i = 0; i < 12; ++i) a[i] = _mm256_fmadd_ps(a[i], m, c);
      __m256 s = a[0];
      for (int i = 1; i < 12; ++i) s = _mm256_add_ps(s, a[i]);
      _mm256_storeu_ps(&sink[t * 16], s);
#else
      constexpr int kLanes = 1;
      float a = 1;
      for (int64_t k = 0; k < iters; ++k) a = a * 0.999999f + 1e-7f;
      sink[t * 16] = a;
#endif
      (void)kLanes;
      thread_cpu[t] = cpu_seconds(CLOCK_THREAD_CPUTIME_ID) - c0;
    });
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
#if defined(__AVX512F__)
    const double lanes = 16;
#elif defined(__AVX2__)
    const double lanes = 8;
#else
    const double lanes = 1;
#endif
    const double flop = 2.0 * lanes * double(iters / 12 * 12);
    best = std::max(best, flop * pool.size() / s * 1e-9);
    for (double c : thread_cpu) g_peak_gflops_per_cpu_second = std::max(g_peak_gflops_per_cpu_second, flop / c * 1e-9);
    benchmark::DoNotOptimize(sink.data());
  }
  return best;
}

double g_peak_gflops = 0;

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
// 12 independent vdpbf16ps chains: 64 FLOP (32 bf16 products, each a multiply and an add) each.
__attribute__((target("avx512f,avx512bf16"))) void bf16_dot_loop(int64_t iters, float* sink) {
  __m512 a[12];
  for (int i = 0; i < 12; ++i) a[i] = _mm512_set1_ps(1.0f + i * 1e-3f);
  const __m512i b = _mm512_set1_epi32(0x3F803F80), c = _mm512_set1_epi32(0x33D633D6);  // bf16 1.0, 1e-7
  for (int64_t k = 0; k < iters / 12; ++k)
#pragma GCC unroll 12
    for (int i = 0; i < 12; ++i) a[i] = _mm512_dpbf16_ps(a[i], (__m512bh)b, (__m512bh)c);
  __m512 s = a[0];
  for (int i = 1; i < 12; ++i) s = _mm512_add_ps(s, a[i]);
  _mm512_storeu_ps(sink, s);
}

// GFLOP/s of the bf16 dot-product loop on every pool thread (0 without avx512_bf16).
double measure_bf16_peak_gflops() {
  if (!pleno::bf16_available()) return 0;
  ThreadPool& pool = ThreadPool::global();
  const int64_t iters = 20'000'000;
  double best = 0;
  for (int rep = 0; rep < 3; ++rep) {
    std::vector<float> sink(pool.size() * 16);
    auto t0 = std::chrono::steady_clock::now();
    pool.run_on_all([&](int t) { bf16_dot_loop(iters, &sink[t * 16]); });
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    best = std::max(best, 64.0 * double(iters / 12 * 12) * pool.size() / s * 1e-9);
    benchmark::DoNotOptimize(sink.data());
  }
  return best;
}
#else
double measure_bf16_peak_gflops() { return 0; }
#endif

nlohmann::json net_config_fp32(int which) {
  switch (which) {
    case 0: return {{"type", "mlp"}, {"n_input_dims", 32}, {"n_output_dims", 16}, {"n_neurons", 64}, {"n_hidden_layers", 1}};
    case 1:
      return {{"type", "mlp"}, {"n_input_dims", 32}, {"n_output_dims", 3}, {"n_neurons", 64}, {"n_hidden_layers", 2},
              {"output_activation", "sigmoid"}};
    default:
      return {{"type", "mlp"}, {"n_input_dims", 32}, {"n_output_dims", 3}, {"n_neurons", 128}, {"n_hidden_layers", 3},
              {"output_activation", "sigmoid"}};
  }
}
nlohmann::json net_config(int which, bool bf16) {
  nlohmann::json c = net_config_fp32(which);
  c["precision"] = bf16 ? "bf16" : "fp32";
  return c;
}
const char* net_name(int which) { return which == 0 ? "32-64-16" : which == 1 ? "32-64-64-3" : "32-128x3-3"; }

struct Setup {
  Mlp mlp;
  int64_t n;
  std::vector<float> params, x, y, dy, dparams, dx;
  Setup(int which, bool bf16, int64_t n_points) : mlp(net_config(which, bf16)), n(n_points) {
    params.resize(mlp.n_params());
    mlp.init_params(params.data(), 1);
    std::mt19937 rng(2);
    std::uniform_real_distribution<float> u(-1, 1);
    x.resize(size_t(n) * mlp.n_inputs());
    for (auto& v : x) v = u(rng);
    y.resize(size_t(n) * mlp.n_outputs());
    dy.resize(y.size());
    for (auto& v : dy) v = u(rng);
    dparams.assign(mlp.n_params(), 0.0f);
    dx.resize(x.size());
  }
};

enum Mode { kForward, kBackward, kForwardBackward };

void bm_mlp(benchmark::State& state, Mode mode) {
  const int which = int(state.range(0));
  Setup s(which, state.range(2) != 0, state.range(1));
  std::unique_ptr<pleno::ModuleContext> ctx;
  {
    // Warm-up outside the timing: the first pass faults in the activation buffers (recycled
    // from then on) and the per-thread scratch.
    auto c = s.mlp.forward(s.x.data(), s.n, s.params.data(), s.y.data(), true);
    s.mlp.backward(c.get(), s.x.data(), s.n, s.params.data(), s.dy.data(), s.dparams.data(), s.dx.data());
  }
  if (mode == kBackward) ctx = s.mlp.forward(s.x.data(), s.n, s.params.data(), s.y.data(), true);
  const auto t0 = std::chrono::steady_clock::now();
  const double cpu0 = cpu_seconds(CLOCK_PROCESS_CPUTIME_ID);
  for (auto _ : state) {
    if (mode == kForward) {
      s.mlp.forward(s.x.data(), s.n, s.params.data(), s.y.data(), false);
    } else if (mode == kBackward) {
      s.mlp.backward(ctx.get(), s.x.data(), s.n, s.params.data(), s.dy.data(), s.dparams.data(), s.dx.data());
    } else {
      auto c = s.mlp.forward(s.x.data(), s.n, s.params.data(), s.y.data(), true);
      s.mlp.backward(c.get(), s.x.data(), s.n, s.params.data(), s.dy.data(), s.dparams.data(), s.dx.data());
    }
    benchmark::DoNotOptimize(s.y.data());
    benchmark::DoNotOptimize(s.dparams.data());
  }
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const double cpu = cpu_seconds(CLOCK_PROCESS_CPUTIME_ID) - cpu0;
  double flops = 0;
  if (mode != kBackward) flops += s.mlp.flops_per_point_forward();
  if (mode != kForward) flops += s.mlp.flops_per_point_backward(true);
  const double points = double(state.iterations()) * s.n;
  state.counters["points/s"] = benchmark::Counter(points, benchmark::Counter::kIsRate);
  state.counters["GFLOP/s"] = benchmark::Counter(points * flops * 1e-9, benchmark::Counter::kIsRate);
  state.counters["peak_frac"] = points * flops * 1e-9 / seconds / g_peak_gflops;
  state.counters["cpu_peak_frac"] = points * flops * 1e-9 / cpu / g_peak_gflops_per_cpu_second;
  state.SetLabel(std::string(net_name(which)) + " " + pleno::simd_path_name(s.mlp.simd_path()) + " " +
                 pleno::precision_name(s.mlp.precision()) +
                 (state.range(2) != 0 && s.mlp.precision() != pleno::Precision::kBf16 ? " (bf16 unavailable)" : ""));
}

void args(benchmark::internal::Benchmark* b) {
  for (int which : {0, 1, 2})
    for (int64_t n : {int64_t(1) << 16, int64_t(1) << 18})
      for (int bf16 : {0, 1}) b->Args({which, n, bf16});
  b->ArgNames({"net", "n", "bf16"});
  b->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(0.5);
}

}  // namespace

BENCHMARK_CAPTURE(bm_mlp, forward, kForward)->Apply(args);
BENCHMARK_CAPTURE(bm_mlp, backward, kBackward)->Apply(args);
BENCHMARK_CAPTURE(bm_mlp, forward_backward, kForwardBackward)->Apply(args);

int main(int argc, char** argv) {
  if (const char* t = std::getenv("PLENO_THREADS")) ThreadPool::set_global_threads(std::atoi(t));
  benchmark::Initialize(&argc, argv);
  g_peak_gflops = measure_fma_peak_gflops();
  std::printf("measured fp32 FMA peak: %.1f GFLOP/s on %d threads (wall clock); %.1f GFLOP per CPU-second of one thread\n",
              g_peak_gflops, ThreadPool::global().size(), g_peak_gflops_per_cpu_second);
  benchmark::AddCustomContext("fma_peak_gflops", std::to_string(g_peak_gflops));
  const double bf16_peak = measure_bf16_peak_gflops();
  if (bf16_peak > 0) {
    std::printf("measured bf16 dot-product peak (vdpbf16ps): %.1f GFLOP/s = %.2f x the fp32 FMA peak (theory: 2x)\n",
                bf16_peak, bf16_peak / g_peak_gflops);
    benchmark::AddCustomContext("bf16_peak_gflops", std::to_string(bf16_peak));
  }
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
