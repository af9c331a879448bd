#pragma once
// Occupancy grid over the field's normalised box [0, 1]^3 (instant-ngp): a resolution^3 grid
// of density estimates kept as an exponential moving maximum, and a bitfield of the cells worth
// sampling. Rays march with a fixed step through occupied cells and jump over empty ones.
//
// Cell values are optical thickness of one marching step, sigma * step (dimensionless), so the
// threshold reads as "a step here would be at least ~1% opaque".
#include <cstdint>
#include <functional>
#include <vector>

namespace pleno {

// Density callback: pos [n, 3] in [0, 1]^3 -> sigma [n] (per world unit).
using DensityFn = std::function<void(const float* pos, int64_t n, float* sigma)>;

class OccupancyGrid {
 public:
  static constexpr float kMaxThreshold = 0.01f;

  explicit OccupancyGrid(int resolution = 128);

  int resolution() const { return m_res; }
  int64_t cell_count() const { return int64_t(m_res) * m_res * m_res; }

  // One EMA update: value = max(value * decay, sigma(random point in cell) * step), where the
  // density is evaluated in a random `fraction` of the cells (the others only decay), then occupancy = value > threshold with threshold = min(kMaxThreshold, mean value). The
  // threshold can therefore never empty the grid while any cell has density (at least the
  // cells above the mean stay occupied). Deterministic for a seed.
  void update(const DensityFn& density, float step, uint64_t seed, float decay = 0.95f, float fraction = 1.0f);
  // Marks every cell occupied (before the first update: warm-up).
  void fill(bool occupied);

  bool occupied_cell(int x, int y, int z) const {
    const int64_t i = index(x, y, z);
    return (m_bits[i >> 6] >> (i & 63)) & 1;
  }
  // p in [0, 1]^3 (outside -> false).
  bool occupied(float x, float y, float z) const;
  double occupied_fraction() const;
  float threshold() const { return m_threshold; }
  int updates() const { return m_updates; }

  // Marches the ray p(t) = o + t d (o, d in normalised-box units per world t) from t0 to t1 with
  // step dt, starting at t0 + jitter * dt, emitting [t, t + dt] intervals in occupied cells and
  // jumping over empty cells. Writes up to max_samples (t_begin, t_end) pairs into t_out
  // [2 * max_samples]; returns the count.
  int march(const float o[3], const float d[3], float t0, float t1, float dt, float jitter, int max_samples,
            float* t_out) const;

  // Raw state for snapshots and the viewer. values: [res^3], x fastest.
  const std::vector<float>& values() const { return m_values; }
  void set_state(std::vector<float> values, int updates);

 private:
  int64_t index(int x, int y, int z) const { return (int64_t(z) * m_res + y) * m_res + x; }
  void rebuild_bits();

  int m_res;
  std::vector<float> m_values;
  std::vector<uint64_t> m_bits;
  float m_threshold = kMaxThreshold;
  int m_updates = 0;
};

}  // namespace pleno
