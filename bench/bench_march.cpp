// Rays marched per second through an occupancy grid (OccupancyGrid::march and march_many, the
// training step's march phase before its density pass). The grid is a trained one when
// PLENO_SNAPSHOT names a snapshot of a bounded scene (e.g. lego_half after a few hundred steps),
// else three balls filling ~5% of the box. Rays start on a sphere around the box as cameras do
// and aim near its centre; the argument is the samples a ray may take (4: the first round of the
// training march; 1024: whole rays).
//   PLENO_SNAPSHOT=runs/lego/snapshot.pleno bench_march
#include <benchmark/benchmark.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <random>
#include <vector>

#include "core/camera/rays.h"
#include "core/nerf/snapshot.h"
#include "core/nerf/trainer.h"
#include "core/render/occupancy_grid.h"

namespace {

using namespace pleno;

struct Scene {
  OccupancyGrid grid{128, 1};
  float dt = 0;  // world units
  std::vector<float> o, d, t0, t1, jitter;
};

const Scene& scene() {
  static const Scene scene_ = [] {
    Scene sc;
    const float box_side = 3.0f;  // world units (lego_half's box)
    if (const char* path = std::getenv("PLENO_SNAPSHOT")) {
      const auto model = model_from_snapshot(load_snapshot(path));
      sc.grid = model->grid();
      sc.dt = model->step_size();
    } else {
      sc.dt = std::sqrt(3.0f) * box_side / 512.0f;
      sc.grid.update(
          [](const float* p, int64_t n, float* sigma) {
            const float c[3][3] = {{0.5f, 0.5f, 0.5f}, {0.3f, 0.6f, 0.45f}, {0.65f, 0.35f, 0.55f}};
            for (int64_t i = 0; i < n; ++i) {
              sigma[i] = 0;
              for (const auto& b : c) {
                const float dx = p[3 * i] - b[0], dy = p[3 * i + 1] - b[1], dz = p[3 * i + 2] - b[2];
                if (dx * dx + dy * dy + dz * dz < 0.015f) sigma[i] = 50.0f;
              }
            }
          },
          sc.dt, 1);
    }
    std::mt19937 rng(7);
    std::normal_distribution<float> g(0.0f, 1.0f);
    std::uniform_real_distribution<float> u(0.0f, 1.0f);
    const int n = 1 << 15;
    for (int r = 0; r < n; ++r) {
      float s[3] = {g(rng), g(rng), g(rng)};
      const float ls = std::sqrt(s[0] * s[0] + s[1] * s[1] + s[2] * s[2]);
      float o[3], d[3];
      for (int a = 0; a < 3; ++a) o[a] = 0.5f + 1.33f * s[a] / ls;  // 4 world units from the centre
      for (int a = 0; a < 3; ++a) d[a] = 0.5f + 0.4f * (2.0f * u(rng) - 1.0f) - o[a];
      const float ld = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
      for (float& v : d) v /= ld * box_side;  // box units per world unit
      const RayInterval box = intersect_aabb(Eigen::Vector3f(o[0], o[1], o[2]), Eigen::Vector3f(d[0], d[1], d[2]),
                                             Eigen::AlignedBox3f(Eigen::Vector3f::Zero(), Eigen::Vector3f::Ones()));
      if (box.empty()) continue;
      for (int a = 0; a < 3; ++a) {
        sc.o.push_back(o[a]);
        sc.d.push_back(d[a]);
      }
      sc.t0.push_back(box.t_near);
      sc.t1.push_back(box.t_far);
      sc.jitter.push_back(u(rng));
    }
    return sc;
  }();
  return scene_;
}

void BM_March(benchmark::State& st) {
  const Scene& s = scene();
  const int max_samples = int(st.range(0));
  std::vector<float> t(2 * size_t(max_samples));
  const int64_t n = int64_t(s.t0.size());
  int64_t samples = 0;
  for (auto _ : st) {
    for (int64_t r = 0; r < n; ++r)
      samples += s.grid.march(&s.o[3 * r], &s.d[3 * r], s.t0[r], s.t1[r], s.dt, s.jitter[r], max_samples, t.data());
    benchmark::DoNotOptimize(t.data());
  }
  st.counters["rays/s"] = benchmark::Counter(double(st.iterations() * n), benchmark::Counter::kIsRate);
  st.counters["samples/ray"] = double(samples) / double(st.iterations() * n);
}
BENCHMARK(BM_March)->Arg(4)->Arg(1024)->Unit(benchmark::kMillisecond);

// The same rays through OccupancyGrid::march_many (the training and render march's path:
// several rays' walks interleaved), each into its own slots.
void BM_MarchMany(benchmark::State& st) {
  const Scene& s = scene();
  const int max_samples = int(st.range(0));
  const int64_t n = int64_t(s.t0.size());
  std::vector<float> t(2 * size_t(max_samples) * size_t(n));
  std::vector<int> counts(static_cast<size_t>(n));
  std::vector<OccupancyGrid::MarchRay> rays(static_cast<size_t>(n));
  for (int64_t r = 0; r < n; ++r) {
    OccupancyGrid::MarchRay& m = rays[size_t(r)];
    for (int a = 0; a < 3; ++a) {
      m.o[a] = s.o[3 * size_t(r) + a];
      m.d[a] = s.d[3 * size_t(r) + a];
    }
    m.t0 = s.t0[size_t(r)];
    m.t1 = s.t1[size_t(r)];
    m.jitter = s.jitter[size_t(r)];
    m.max_samples = max_samples;
    m.t_out = t.data() + 2 * size_t(max_samples) * size_t(r);
    m.count = &counts[size_t(r)];
  }
  int64_t samples = 0;
  for (auto _ : st) {
    s.grid.march_many(rays.data(), n, s.dt);
    for (const int c : counts) samples += c;
    benchmark::DoNotOptimize(t.data());
  }
  st.counters["rays/s"] = benchmark::Counter(double(st.iterations() * n), benchmark::Counter::kIsRate);
  st.counters["samples/ray"] = double(samples) / double(st.iterations() * n);
}
BENCHMARK(BM_MarchMany)->Arg(4)->Arg(1024)->Unit(benchmark::kMillisecond);

// One occupancy refresh (OccupancyGrid::update) of a 128^3 grid with arg 0 cascades, sampling
// arg 1 percent of the cells, against the three balls' density (nearly free): the refresh's own
// work, the pick, the sample points, the merge and the rebuild of bits and blocks, without the
// field's cost (the trainer's refresh adds a density query per sampled cell).
void BM_GridUpdate(benchmark::State& st) {
  OccupancyGrid grid(128, int(st.range(0)));
  const float fraction = float(st.range(1)) / 100.0f;
  const auto balls = [](const float* p, int64_t n, float* sigma) {
    for (int64_t i = 0; i < n; ++i) {
      const float dx = p[3 * i] - 0.5f, dy = p[3 * i + 1] - 0.5f, dz = p[3 * i + 2] - 0.5f;
      sigma[i] = dx * dx + dy * dy + dz * dz < 0.015f ? 50.0f : 0.0f;
    }
  };
  uint64_t seed = 1;
  for (auto _ : st) grid.update(balls, 0.01f, seed++, 0.95f, fraction);
  st.counters["cells/s"] =
      benchmark::Counter(double(st.iterations()) * double(grid.cell_count()), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_GridUpdate)->ArgsProduct({{1, 3}, {25, 100}})->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
