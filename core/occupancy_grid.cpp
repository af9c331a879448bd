#include "core/occupancy_grid.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>

#include "core/error.h"
#include "core/thread_pool.h"

namespace pleno {

OccupancyGrid::OccupancyGrid(int resolution) : m_res(resolution) {
  if (resolution < 1 || resolution > 1024) throw Error(error_text("", "occupancy.resolution", "expected 1..1024"));
  m_values.assign(size_t(cell_count()), 0.0f);
  m_bits.assign(size_t((cell_count() + 63) / 64), 0);
  fill(true);
}

void OccupancyGrid::fill(bool occupied) {
  std::fill(m_bits.begin(), m_bits.end(), occupied ? ~uint64_t(0) : 0);
}

void OccupancyGrid::set_state(std::vector<float> values, int updates) {
  if (int64_t(values.size()) != cell_count()) throw Error("occupancy grid: state size does not match resolution");
  m_values = std::move(values);
  m_updates = updates;
  if (m_updates > 0)
    rebuild_bits();
  else
    fill(true);
}

void OccupancyGrid::update(const DensityFn& density, float step, uint64_t seed, float decay, float fraction) {
  const int64_t n = cell_count();
  // Which cells get a fresh density sample this time: all, or a deterministic random subset.
  std::vector<int64_t> cells;
  std::mt19937_64 pick(seed ^ 0x9E3779B97F4A7C15ull);
  std::uniform_real_distribution<float> u01(0.0f, 1.0f);
  cells.reserve(size_t(fraction >= 1.0f ? n : n * fraction * 1.1 + 64));
  for (int64_t i = 0; i < n; ++i)
    if (fraction >= 1.0f || u01(pick) < fraction) cells.push_back(i);
  std::vector<float> fresh(size_t(n), 0.0f);
  // Evaluated in chunks so the callback sees batches big enough to parallelise.
  const int64_t chunk = int64_t(1) << 16;
  const int64_t m = int64_t(cells.size());
  std::vector<float> pos(static_cast<size_t>(chunk) * 3), sigma(static_cast<size_t>(chunk));
  const float inv = 1.0f / m_res;
  for (int64_t begin = 0; begin < m; begin += chunk) {
    const int64_t count = std::min(chunk, m - begin);
    std::mt19937 rng(static_cast<uint32_t>(seed * 2654435761u + uint64_t(begin / chunk)));
    std::uniform_real_distribution<float> u(0.0f, 1.0f);
    for (int64_t k = 0; k < count; ++k) {
      const int64_t i = cells[size_t(begin + k)];
      const int x = int(i % m_res), y = int((i / m_res) % m_res), z = int(i / (int64_t(m_res) * m_res));
      pos[k * 3 + 0] = (x + u(rng)) * inv;
      pos[k * 3 + 1] = (y + u(rng)) * inv;
      pos[k * 3 + 2] = (z + u(rng)) * inv;
    }
    density(pos.data(), count, sigma.data());
    for (int64_t k = 0; k < count; ++k) {
      float s = sigma[k];
      if (!std::isfinite(s) || s < 0) s = s > 0 ? 1e30f : 0.0f;
      fresh[size_t(cells[size_t(begin + k)])] = std::min(s * step, 1e6f);
    }
  }
  for (int64_t i = 0; i < n; ++i) m_values[size_t(i)] = std::max(m_values[size_t(i)] * decay, fresh[size_t(i)]);
  ++m_updates;
  rebuild_bits();
}

void OccupancyGrid::rebuild_bits() {
  double sum = 0;
  for (float v : m_values) sum += v;
  const double mean = sum / double(m_values.size());
  m_threshold = static_cast<float>(std::min<double>(kMaxThreshold, mean));
  std::fill(m_bits.begin(), m_bits.end(), 0);
  for (int64_t i = 0; i < cell_count(); ++i)
    if (m_values[size_t(i)] > m_threshold) m_bits[size_t(i >> 6)] |= uint64_t(1) << (i & 63);
  // A grid whose every value equals the mean (e.g. all zero) would be empty: keep it all
  // occupied instead, so training can never lock itself out of the scene.
  bool any = false;
  for (uint64_t b : m_bits) any |= b != 0;
  if (!any) fill(true);
}

bool OccupancyGrid::occupied(float x, float y, float z) const {
  if (!(x >= 0 && x < 1 && y >= 0 && y < 1 && z >= 0 && z < 1)) return false;
  return occupied_cell(std::min(int(x * m_res), m_res - 1), std::min(int(y * m_res), m_res - 1),
                       std::min(int(z * m_res), m_res - 1));
}

double OccupancyGrid::occupied_fraction() const {
  int64_t c = 0;
  for (uint64_t b : m_bits) c += __builtin_popcountll(b);
  // Bits past cell_count() in the last word are never set by rebuild_bits but are by fill().
  c = std::min(c, cell_count());
  return double(c) / double(cell_count());
}

int OccupancyGrid::march(const float o[3], const float d[3], float t0, float t1, float dt, float jitter,
                         int max_samples, float* t_out) const {
  int count = 0;
  if (!(t1 > t0) || !(dt > 0)) return 0;
  const float res = float(m_res);
  float t = t0 + jitter * dt;
  while (t < t1 && count < max_samples) {
    const float tm = t + 0.5f * dt;
    const float px = o[0] + tm * d[0], py = o[1] + tm * d[1], pz = o[2] + tm * d[2];
    const int cx = std::clamp(int(px * res), 0, m_res - 1), cy = std::clamp(int(py * res), 0, m_res - 1),
              cz = std::clamp(int(pz * res), 0, m_res - 1);
    if (occupied_cell(cx, cy, cz)) {
      t_out[2 * count] = t;
      t_out[2 * count + 1] = std::min(t + dt, t1);
      ++count;
      t += dt;
      continue;
    }
    // Jump to where the ray leaves this cell, on the step lattice t0 + jitter*dt + k*dt.
    float t_exit = std::numeric_limits<float>::infinity();
    const float p[3] = {px, py, pz};
    const int c[3] = {cx, cy, cz};
    for (int a = 0; a < 3; ++a) {
      if (d[a] > 0)
        t_exit = std::min(t_exit, tm + ((c[a] + 1) / res - p[a]) / d[a]);
      else if (d[a] < 0)
        t_exit = std::min(t_exit, tm + (c[a] / res - p[a]) / d[a]);
    }
    if (!std::isfinite(t_exit)) break;
    const float k = std::ceil((t_exit - 0.5f * dt - t) / dt);
    t += std::max(1.0f, k) * dt;
  }
  return count;
}

}  // namespace pleno
