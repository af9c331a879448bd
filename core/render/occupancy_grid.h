#pragma once
// Occupancy grid over the field's normalised box [0, 1]^3 (instant-ngp): a resolution^3 grid
// of density estimates kept as an exponential moving maximum, and a bitfield of the cells worth
// sampling. Rays march with a fixed step through occupied cells and jump over empty ones.
//
// Cell values are optical thickness of one step, sigma * step (dimensionless; the step is the
// caller's: NerfModel passes instant-ngp's step length, whatever its march's step), so the
// threshold reads as "a step here would be at least ~1% opaque".
#include <cstdint>
#include <functional>
#include <vector>

namespace pleno {

// Density callback: pos [n, 3] in [0, 1]^3 -> sigma [n] (per world unit).
using DensityFn = std::function<void(const float* pos, int64_t n, float* sigma)>;

// Cascades (instant-ngp, for scenes whose box is aabb_scale times the region of interest): cascade
// k covers the centred cube of side 2^-k in box units, each at resolution^3; cascade 0 is the
// whole box, cascade n_cascades-1 the innermost (instant-ngp's unit cube). A point is looked up
// in the finest cascade containing it; the cells of a cascade hidden under a finer one are never
// used (nor updated).
class OccupancyGrid {
 public:
  // instant-ngp's threshold: a cell is worth sampling when one of its steps is ~1% opaque.
  static constexpr float kMaxThreshold = 0.01f;

  explicit OccupancyGrid(int resolution = 128, int cascades = 1);

  int resolution() const { return m_res; }
  int cascades() const { return m_cascades; }
  int64_t cells_per_cascade() const { return int64_t(m_res) * m_res * m_res; }
  int64_t cell_count() const { return cells_per_cascade() * m_cascades; }

  // A cell's value before anything measured it: it counts as occupied, and its first
  // measurement replaces it (no decayed maximum with a made-up start value).
  static constexpr float kUnknown = -1.0f;

  // One EMA update: value = max(value * decay, candidate). The candidates of a cell are
  // sigma(random point in the cell) * step for a random `fraction` of the used cells, and the
  // maximum of sigma * step over the training samples accumulate()d in it since the last update
  // (instant-ngp refreshes every cell in its first 256 steps; fed by the samples, a small random
  // fraction is enough: rays visit the cells they need). Cells without a candidate only decay;
  // a cell never measured stays unknown and occupied. Then occupancy = unknown or value >
  // threshold, threshold = min(threshold_cap(), mean value over the measured used cells): the grid
  // can never empty while any cell has density (at least the cells above the mean stay
  // occupied). Deterministic for a seed and the same accumulated samples.
  void update(const DensityFn& density, float step, uint64_t seed, float decay = 0.95f, float fraction = 1.0f);
  // Records densities the trainer already computed: pos [n, 3] in [0, 1]^3 (outside: ignored),
  // sigma [n] per world unit; the next update() takes each cell's maximum of sigma * step.
  // Order-independent (thread count and sample order do not change the result).
  void accumulate(const float* pos, const float* sigma, int64_t n, float step);
  // Marks every cell occupied (before the first update: warm-up).
  void fill(bool occupied);
  // The largest threshold (kMaxThreshold unless set; in (0, 1]); applies from the next update
  // or set_state().
  void set_threshold_cap(float cap);
  static bool valid_threshold_cap(float cap) { return cap > 0.0f && cap <= 1.0f; }
  float threshold_cap() const { return m_cap; }

  bool occupied_cell(int x, int y, int z, int cascade = 0) const {
    const int64_t i = index(x, y, z, cascade);
    return (m_bits[size_t(i >> 6)] >> (i & 63)) & 1;
  }
  // With one cascade: the chessboard distance, in cells, from cell (x, y, z) to the nearest
  // occupied cell (0: it is occupied; 255 when that is 255 or more, or when nothing is). Every
  // cell nearer than that is empty: the march leaves their cube in one jump. -1 with cascades.
  int cell_distance(int x, int y, int z) const {
    if (m_cell_dist.empty()) return -1;
    return m_cell_dist[size_t(index(x, y, z, 0))];
  }
  // The finest cascade containing box point p (p outside [0, 1]^3 -> 0).
  int cascade_of(float x, float y, float z) const;
  // p in [0, 1]^3, looked up in its finest cascade (outside -> false).
  bool occupied(float x, float y, float z) const;
  // Fraction of the box's volume that is occupied (each cascade weighted by the volume only it covers).
  double occupied_fraction() const;
  float threshold() const { return m_threshold; }
  int updates() const { return m_updates; }

  // Marches the ray p(t) = o + t d (o, d in normalised-box units per world t) from t0 to t1,
  // emitting [t, t + dt] intervals in occupied cells and jumping over empty cells. Writes up to
  // max_samples (t_begin, t_end) pairs into t_out [2 * max_samples]; returns the count.
  //   cone == 0: a fixed step dt from t0 + jitter * dt, on that lattice (empty cells skipped
  //              by whole steps).
  //   cone > 0:  dt inside the innermost cascade; outside it the step grows with distance,
  //              clamp(t * cone, dt, dt * 2^(cascades-1-k)) in cascade k (instant-ngp's cone
  //              stepping, bounded by the cascade's cell size ratio).
  int march(const float o[3], const float d[3], float t0, float t1, float dt, float jitter, int max_samples,
            float* t_out, float cone = 0.0f) const;
  // One ray of march_many(): march()'s arguments, and where its sample count goes.
  struct MarchRay {
    float o[3], d[3], t0, t1, jitter;
    int max_samples;
    float* t_out;  // [2 * max_samples]
    int* count;
  };
  // march() of each of n rays (the same samples). With one cascade and a fixed step the rays'
  // walks are interleaved: each walk is a chain of dependent lookups, and several chains side
  // by side keep the core busy while each waits on its lookups.
  void march_many(const MarchRay* rays, int64_t n, float dt, float cone = 0.0f) const;

  // Raw state for snapshots and the viewer. values: [cascades][res^3], x fastest.
  const std::vector<float>& values() const { return m_values; }
  void set_state(std::vector<float> values, int updates);

 private:
  int64_t index(int x, int y, int z, int c) const { return ((int64_t(c) * m_res + z) * m_res + y) * m_res + x; }
  // Cell i of values(): cascade and coordinates.
  void coords(int64_t i, int* c, int* x, int* y, int* z) const {
    const int64_t per = cells_per_cascade(), j = i % per;
    *c = int(i / per);
    *x = int(j % m_res);
    *y = int((j / m_res) % m_res);
    *z = int(j / (int64_t(m_res) * m_res));
  }
  // Whether a cell of cascade c lies under cascade c + 1 (never looked up).
  bool hidden(int x, int y, int z, int c) const;
  // march() for one cascade and a fixed step.
  int march_single(const float o[3], const float d[3], float t0, float t1, float dt, float jitter, int max_samples,
                   float* t_out) const;
  void cell_of(float x, float y, float z, int c, int* cell) const;
  // fn(i, hidden) for the cells i in [lo, hi) in order, hidden = whether cell i lies under the
  // next cascade (its coordinates followed step by step, not divided out of i for every cell).
  template <class F>
  void for_cells(int64_t lo, int64_t hi, F&& fn) const;
  void rebuild_bits();
  // Block and cell distances after the bits changed.
  void rebuild_distances();
  void rebuild_blocks();
  // cell_distance() of every cell.
  void rebuild_cell_distances();
  // Chessboard distance in blocks of kBlock^3 cells from the block holding cell (x, y, z) of
  // cascade c to the nearest block that has an occupied cell or lies under cascade c + 1 (0:
  // this block is one; at most 255): every block nearer than that is empty, so a ray may leave
  // their cube in one jump. 0 when blocks do not tile the grid (no jumps).
  int block_distance(int x, int y, int z, int c) const {
    if (m_block_dist.empty()) return 0;
    const int r = m_res / kBlock;
    return m_block_dist[size_t(((int64_t(c) * r + z / kBlock) * r + y / kBlock) * r + x / kBlock)];
  }
  static constexpr int kBlock = 4;
  // Blocks tile each cascade and never straddle the part hidden under the next cascade.
  bool blocks_align() const { return m_res % kBlock == 0 && (m_cascades == 1 || (m_res / 4) % kBlock == 0); }

  int m_res;
  int m_cascades;
  std::vector<float> m_values;  // kUnknown or >= 0
  std::vector<float> m_seen;    // accumulate()d candidates since the last update, or empty
  std::vector<uint64_t> m_bits;
  std::vector<uint8_t> m_block_dist;  // [cascades][(res / kBlock)^3]: block_distance()
  std::vector<uint8_t> m_cell_dist;   // [res^3] with one cascade (else empty): cell_distance()
  float m_threshold = kMaxThreshold;
  float m_cap = kMaxThreshold;
  int m_updates = 0;
};

}  // namespace pleno
