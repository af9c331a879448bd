// The whole "ngp" field (hash grid + density MLP + SH + colour MLP, make_field("ngp") with its
// defaults: the instant-ngp recipe) forward + backward on a training-sized batch, fp32 and bf16
// MLP products side by side. Issue target: >= 2 M points/s on 2 cores.
//   bench_field [--benchmark_filter=...]   (threads: PLENO_THREADS env, default all cores)
// Args: precision (0 = fp32, 1 = bf16), point order (0 = ray-ordered: 1024 rays x 256 samples,
// as a NeRF batch; 1 = uniformly random). Counters: points/s (wall clock), points/s_cpu (per
// CPU-second x threads: the rate with the cores to itself) and the MLPs' GFLOP/s.
#include <benchmark/benchmark.h>

#include <malloc.h>

#include <chrono>
#include <cmath>
#include <ctime>
#include <cstdlib>
#include <vector>

#include "bench/bench_points.h"
#include "core/nerf/field.h"
#include "core/nn/mlp.h"
#include "core/util/thread_pool.h"

namespace pleno {
namespace {

constexpr int64_t kBatch = 1 << 18;

double process_cpu_seconds() {
  timespec ts;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

nlohmann::json field_config(bool bf16) {
  nlohmann::json cfg = default_field_config("ngp");
  const char* p = bf16 ? "bf16" : "fp32";
  cfg["density_mlp"]["precision"] = p;
  cfg["colour_mlp"]["precision"] = p;
  return cfg;
}

// Forward + backward FLOPs of the two MLPs per point (the hash grid's interpolation is not
// counted: it is bound by table loads, not arithmetic).
double mlp_flops_per_point(const nlohmann::json& cfg) {
  nlohmann::json d = cfg["density_mlp"], c = cfg["colour_mlp"];
  d["type"] = c["type"] = "mlp";
  d["n_input_dims"] = cfg["grid"]["n_levels"].get<int>() * cfg["grid"]["n_features_per_level"].get<int>();
  const int geo = d.value("n_output_dims", 16);
  const int deg = cfg["direction_encoding"].value("degree", 4);
  c["n_input_dims"] = geo + deg * deg;
  c["n_output_dims"] = 3;
  Mlp dm(d), cm(c);
  return dm.flops_per_point_forward() + dm.flops_per_point_backward(true) + cm.flops_per_point_forward() +
         cm.flops_per_point_backward(true);
}

void BM_NgpField(benchmark::State& state) {
  const bool bf16 = state.range(0) != 0;
  const bool rays = state.range(1) == 0;
  const nlohmann::json cfg = field_config(bf16);
  std::unique_ptr<Field> field = make_field(cfg);
  std::vector<float> params(field->n_params()), grads(field->n_params(), 0.0f);
  field->init_params(params.data(), 1);
  std::vector<float> dirs;
  std::vector<float> pos = rays ? bench::ray_points(kBatch, 2, 256, &dirs) : bench::uniform_points(kBatch, 3, 2);
  if (!rays) {
    dirs = bench::uniform_points(kBatch, 3, 4);
    for (int64_t i = 0; i < kBatch; ++i) {
      float* d = &dirs[size_t(i) * 3];
      const float len = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]) + 1e-6f;
      for (int j = 0; j < 3; ++j) d[j] = d[j] / len;
    }
  }
  std::vector<float> sigma(kBatch), rgb(size_t(kBatch) * 3);
  std::vector<float> d_sigma = bench::uniform_points(kBatch, 1, 5), d_rgb = bench::uniform_points(kBatch, 3, 6);
  {
    // Warm-up outside the timing: the first pass faults in every buffer.
    auto ctx = field->forward(pos.data(), dirs.data(), kBatch, params.data(), sigma.data(), rgb.data(), true);
    field->backward(ctx.get(), pos.data(), dirs.data(), kBatch, params.data(), d_sigma.data(), d_rgb.data(),
                    grads.data());
  }
  const double cpu0 = process_cpu_seconds();
  for (auto _ : state) {
    auto ctx = field->forward(pos.data(), dirs.data(), kBatch, params.data(), sigma.data(), rgb.data(), true);
    field->backward(ctx.get(), pos.data(), dirs.data(), kBatch, params.data(), d_sigma.data(), d_rgb.data(),
                    grads.data());
    benchmark::DoNotOptimize(grads.data());
  }
  const double cpu = process_cpu_seconds() - cpu0;
  const double pts = double(state.iterations()) * kBatch;
  state.counters["points/s"] = benchmark::Counter(pts, benchmark::Counter::kIsRate);
  // The machine is shared: points per CPU-second of this process times the thread count is
  // what the run would reach with the cores to itself (close to points/s on a quiet machine).
  state.counters["points/s_cpu"] = pts / cpu * ThreadPool::global().size();
  state.counters["MLP_GFLOP/s"] = benchmark::Counter(pts * mlp_flops_per_point(cfg) * 1e-9, benchmark::Counter::kIsRate);
  state.counters["threads"] = ThreadPool::global().size();
  const bool ran_bf16 = bf16 && bf16_available();
  state.SetLabel(std::string(ran_bf16 ? "bf16" : "fp32") + (bf16 && !ran_bf16 ? " (bf16 unavailable)" : "") +
                 (rays ? " ray-ordered" : " uniform"));
}

BENCHMARK(BM_NgpField)
    ->ArgNames({"bf16", "uniform"})
    ->Args({0, 0})
    ->Args({1, 0})
    ->Args({0, 1})
    ->Args({1, 1})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->MinTime(2);

}  // namespace
}  // namespace pleno

int main(int argc, char** argv) {
  // As the pleno binary (app/main.cpp): keep the field's per-call buffers of tens of MB in the
  // heap instead of fresh, page-faulting mmaps.
  mallopt(M_MMAP_THRESHOLD, 1 << 30);
  mallopt(M_TRIM_THRESHOLD, 1 << 30);
  if (const char* t = std::getenv("PLENO_THREADS")) pleno::ThreadPool::set_global_threads(std::atoi(t));
  benchmark::Initialize(&argc, argv);
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
