// Adam step over the parameter layout of the default ngp field: a sparse group the size of its
// hash tables (entries a step did not touch keep everything, core/nn/optimizer.h) plus a dense
// MLP group. Arg 0: log2 of the table entries (8 levels x 4 features x 2^T, at most), arg 1: the
// share of the sparse entries touched per step, in percent, arg 2: the features of a table row
// (4: the default 8 x 4 grid; 2: the paper's 16 x 2 and fit-image's hash grid), arg 3: the rows'
// step counts at the start, 0 (a new run: bias corrections at every row) or 100,000 (late in
// training: every row past its bias correction). Counter params/s: parameters scanned per second
// (the trainer's step scans them all).
//
//   build/bench/bench_optimizer --benchmark_min_time=1
#include <benchmark/benchmark.h>

#include <cstdint>
#include <vector>

#include "core/nn/optimizer.h"
#include "core/util/random.h"

namespace pleno {
namespace {

void BM_AdamStep(benchmark::State& state) {
  const size_t n_sparse = size_t(8) * 4 * (size_t(1) << state.range(0)), n_dense = 12 * 1024;
  const double touched = double(state.range(1)) / 100.0;
  const size_t row = size_t(state.range(2));
  const size_t n = n_sparse + n_dense;
  std::vector<ParamGroup> groups(2);
  groups[0].name = "grid";
  groups[0].offset = 0;
  groups[0].size = n_sparse;
  groups[0].sparse = true;
  groups[0].row = int(row);  // the hash grid's rows of features
  groups[1].name = "mlp";
  groups[1].offset = n_sparse;
  groups[1].size = n_dense;
  Adam adam(n, groups, AdamConfig{});
  if (const int64_t age = state.range(3); age > 0)
    adam.set_state(age, 0, std::vector<float>(n, 0.0f), std::vector<float>(n, 0.0f),
                   std::vector<uint32_t>(adam.sparse_row_steps().size(), uint32_t(age)));
  std::vector<float> params(n, 0.01f), grads(n, 0.0f);
  // Touched entries in whole rows (one hash entry), spread at random.
  uint64_t s = 7;
  for (size_t i = 0; i < n_sparse; i += row) {
    s = splitmix64(s);
    if (double(s >> 11) * (1.0 / 9007199254740992.0) < touched)
      for (size_t k = 0; k < row; ++k) grads[i + k] = 1e-3f * float(k + 1);
  }
  for (size_t i = n_sparse; i < n; ++i) grads[i] = 1e-3f;
  for (auto _ : state) {
    benchmark::DoNotOptimize(adam.step(params.data(), grads.data()));
    benchmark::ClobberMemory();
  }
  state.counters["params/s"] = benchmark::Counter(double(state.iterations()) * double(n), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_AdamStep)
    ->ArgsProduct({{18, 19}, {25, 60, 100}, {4, 2}, {0, 100000}})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

}  // namespace
}  // namespace pleno

BENCHMARK_MAIN();
