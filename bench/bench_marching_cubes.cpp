// Marching-cubes throughput (cells/s) and peak memory on an analytic field (a sphere and a
// torus, cheap to evaluate, so the extraction itself dominates):
//   bench_marching_cubes --benchmark_filter=Throughput      cells/s at 128^3 and 256^3
//   bench_marching_cubes --benchmark_filter=PeakMemory      peak RSS during a 512^3 extraction
#include <benchmark/benchmark.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <string>

#include "core/mesh/marching_cubes.h"

namespace {

using namespace pleno;

// Density-like field: 0 outside, rising linearly inside a sphere of radius 0.6 and a torus.
void field(const float* p, int64_t n, float* v) {
  for (int64_t i = 0; i < n; ++i) {
    const float x = p[i * 3], y = p[i * 3 + 1], z = p[i * 3 + 2];
    const float s = 0.6f - std::sqrt(x * x + y * y + z * z);
    const float q = std::sqrt(x * x + z * z) - 0.75f;
    const float t = 0.15f - std::sqrt(q * q + y * y);
    v[i] = 100.0f * std::max(0.0f, std::max(s, t));
  }
}

MarchingCubesOptions options() {
  MarchingCubesOptions o;
  o.iso = 1.0f;
  o.outside_value = 0.0f;
  return o;
}

GridSpec grid(int res) {
  const double lo[3] = {-1, -1, -1}, hi[3] = {1, 1, 1};
  return grid_for_box(lo, hi, res);
}

void BM_Throughput(benchmark::State& st) {
  const GridSpec g = grid(int(st.range(0)));
  MarchingCubesStats s;
  Mesh m;
  for (auto _ : st) {
    m = marching_cubes(field, g, options(), &s);
    benchmark::DoNotOptimize(m.indices.data());
  }
  st.counters["cells/s"] = benchmark::Counter(double(s.cells) * double(st.iterations()), benchmark::Counter::kIsRate);
  st.counters["field_share"] = s.seconds_field / s.seconds_total;
  st.counters["vertices"] = double(m.vertex_count());
  st.counters["triangles"] = double(m.triangle_count());
}
BENCHMARK(BM_Throughput)->Arg(128)->Arg(256)->Unit(benchmark::kMillisecond)->UseRealTime();

// kB from a /proc/self/status line, e.g. "VmHWM:  123456 kB".
double status_kb(const std::string& key) {
  std::ifstream in("/proc/self/status");
  std::string line;
  while (std::getline(in, line))
    if (line.rfind(key + ":", 0) == 0) return std::stod(line.substr(key.size() + 1));
  return -1;
}

void BM_PeakMemory(benchmark::State& st) {
  const GridSpec g = grid(int(st.range(0)));
  double peak_mb = 0, base_mb = 0, mesh_mb = 0;
  Mesh m;
  for (auto _ : st) {
    m = Mesh();
    base_mb = status_kb("VmRSS") / 1024;
    // Resets the peak RSS (VmHWM) to the current RSS (Linux >= 4.0).
    std::ofstream("/proc/self/clear_refs") << "5";
    m = marching_cubes(field, g, options());
    peak_mb = status_kb("VmHWM") / 1024;
    mesh_mb = double(m.positions.capacity() + m.normals.capacity()) * 4 / (1 << 20) +
              double(m.indices.capacity()) * 4 / (1 << 20);
  }
  st.counters["peak_rss_MB"] = peak_mb;
  st.counters["rss_before_MB"] = base_mb;
  st.counters["mesh_MB"] = mesh_mb;
  // What a resolution^3 volume of floats alone would take.
  st.counters["dense_volume_MB"] = double(g.n[0]) * g.n[1] * g.n[2] * 4 / (1 << 20);
  st.counters["vertices"] = double(m.vertex_count());
}
BENCHMARK(BM_PeakMemory)->Arg(512)->Iterations(1)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
