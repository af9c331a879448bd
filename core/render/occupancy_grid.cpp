#include "core/render/occupancy_grid.h"

#include <algorithm>
#include <atomic>
#include <cstring>
#include <cmath>
#include <limits>

#include "core/util/error.h"
#include "core/util/random.h"
#include "core/util/thread_pool.h"

namespace pleno {

OccupancyGrid::OccupancyGrid(int resolution, int cascades) : m_res(resolution), m_cascades(cascades) {
  if (resolution < 1 || resolution > 1024) throw Error(error_text("", "occupancy.resolution", "expected 1..1024"));
  if (cascades < 1 || cascades > 8) throw Error(error_text("", "occupancy.cascades", "expected 1..8"));
  if (cascades > 1 && resolution % 4 != 0)
    throw Error(error_text("", "occupancy.resolution", "expected a multiple of 4 with several cascades"));
  m_values.assign(size_t(cell_count()), kUnknown);
  m_bits.assign(size_t((cell_count() + 63) / 64), 0);
  fill(true);
}

void OccupancyGrid::set_threshold_cap(float cap) {
  if (!valid_threshold_cap(cap))
    throw Error(error_text("", "occupancy_threshold", "expected a number in (0, 1], got " + std::to_string(cap)));
  m_cap = cap;
}

void OccupancyGrid::fill(bool occupied) {
  std::fill(m_bits.begin(), m_bits.end(), occupied ? ~uint64_t(0) : 0);
  rebuild_blocks();
}

void OccupancyGrid::rebuild_blocks() {
  if (!blocks_align()) return;
  const int r = m_res / kBlock;
  const size_t per = size_t(r) * r * r;
  // Seeds: blocks with an occupied cell, and the blocks of a cascade hidden under the next one
  // (never jumped into from outside: the finer cascade's cells are looked up there).
  std::vector<uint8_t> seed(per * size_t(m_cascades), 0);
  // A task a slab of blocks (cascade c, block row zb): it alone writes that slab's seeds.
  ThreadPool::global().parallel_for(int64_t(m_cascades) * r, [&](int64_t b, int64_t e, int) {
    for (int64_t slab = b; slab < e; ++slab) {
      const int c = int(slab / r), zb = int(slab % r);
      for (int z = zb * kBlock; z < (zb + 1) * kBlock; ++z)
        for (int y = 0; y < m_res; ++y)
          for (int x = 0; x < m_res; ++x)
            if (occupied_cell(x, y, z, c) || hidden(x, y, z, c))
              seed[size_t(((int64_t(c) * r + zb) * r + y / kBlock) * r + x / kBlock)] = 1;
    }
  }, 1);
  // Chessboard distance (in blocks) of each empty block to the nearest occupied one, by the
  // two-pass chamfer transform with unit weights over the 26 neighbours (exact for the L-inf
  // metric); 255 caps it, and a grid without occupied blocks keeps 255 everywhere.
  m_block_dist.assign(seed.size(), 0);
  for (int c = 0; c < m_cascades; ++c) {
    uint8_t* dist = m_block_dist.data() + size_t(c) * per;
    const uint8_t* occ = seed.data() + size_t(c) * per;
    for (size_t i = 0; i < per; ++i) dist[i] = occ[i] ? 0 : 255;
    auto at = [&](int x, int y, int z) -> uint8_t& { return dist[(size_t(z) * r + y) * r + x]; };
    for (int pass = 0; pass < 2; ++pass) {
      const int s = pass == 0 ? 1 : -1;  // forward raster order, then backward
      for (int zi = 0; zi < r; ++zi)
        for (int yi = 0; yi < r; ++yi)
          for (int xi = 0; xi < r; ++xi) {
            const int x = pass == 0 ? xi : r - 1 - xi, y = pass == 0 ? yi : r - 1 - yi, z = pass == 0 ? zi : r - 1 - zi;
            uint8_t& v = at(x, y, z);
            if (v == 0) continue;
            // The 13 neighbours that precede (x, y, z) in this pass's raster order.
            for (int dz = -1; dz <= 0; ++dz)
              for (int dy = -1; dy <= 1; ++dy)
                for (int dx = -1; dx <= 1; ++dx) {
                  if (dz == 0 && (dy > 0 || (dy == 0 && dx >= 0))) continue;
                  const int nx = x + s * dx, ny = y + s * dy, nz = z + s * dz;
                  if (nx < 0 || ny < 0 || nz < 0 || nx >= r || ny >= r || nz >= r) continue;
                  const uint8_t n = at(nx, ny, nz);
                  if (n != 255 && n + 1 < v) v = uint8_t(n + 1);
                }
          }
    }
  }
}
void OccupancyGrid::set_state(std::vector<float> values, int updates) {
  if (int64_t(values.size()) != cell_count())
    throw Error(error_text("", "occupancy", "holds " + std::to_string(values.size()) + " values; expected " +
                                               std::to_string(cell_count()) + " (" + std::to_string(m_cascades) +
                                               " cascades of " + std::to_string(m_res) + "^3)"));
  m_values = std::move(values);
  m_updates = updates;
  if (m_updates > 0)
    rebuild_bits();
  else
    fill(true);
}

bool OccupancyGrid::hidden(int x, int y, int z, int c) const {
  if (c + 1 >= m_cascades) return false;
  auto inner = [&](int v) { return 4 * v >= m_res && 4 * (v + 1) <= 3 * m_res; };
  return inner(x) && inner(y) && inner(z);
}

template <class F>
void OccupancyGrid::for_cells(int64_t lo, int64_t hi, F&& fn) const {
  if (lo >= hi) return;
  if (m_cascades == 1) {
    for (int64_t i = lo; i < hi; ++i) fn(i, false);
    return;
  }
  int c, x, y, z;
  coords(lo, &c, &x, &y, &z);
  // A row (c, z, y) crosses cascade c + 1 at x in [res / 4, 3 res / 4) or not at all.
  bool row_crosses = hidden(m_res / 2, y, z, c);
  for (int64_t i = lo; i < hi; ++i) {
    fn(i, row_crosses && 4 * x >= m_res && 4 * (x + 1) <= 3 * m_res);
    if (++x < m_res) continue;
    x = 0;
    if (++y == m_res) {
      y = 0;
      if (++z == m_res) {
        z = 0;
        ++c;
      }
    }
    row_crosses = c < m_cascades && hidden(m_res / 2, y, z, c);
  }
}

int OccupancyGrid::cascade_of(float x, float y, float z) const {
  const float m = 2.0f * std::max({std::fabs(x - 0.5f), std::fabs(y - 0.5f), std::fabs(z - 0.5f)});
  int k = 0;
  float side = 0.5f;  // side of cascade k + 1
  while (k + 1 < m_cascades && m < side) {
    ++k;
    side *= 0.5f;
  }
  return k;
}

void OccupancyGrid::cell_of(float x, float y, float z, int c, int* cell) const {
  const float p[3] = {x, y, z};
  if (c == 0) {
    for (int a = 0; a < 3; ++a) cell[a] = std::clamp(int(p[a] * float(m_res)), 0, m_res - 1);
    return;
  }
  const float scale = float(1 << c) * float(m_res);
  for (int a = 0; a < 3; ++a) cell[a] = std::clamp(int(std::floor((p[a] - 0.5f) * scale + 0.5f * m_res)), 0, m_res - 1);
}

void OccupancyGrid::update(const DensityFn& density, float step, uint64_t seed, float decay, float fraction) {
  const int64_t n = cell_count();
  ThreadPool& pool = ThreadPool::global();
  // Which cells get a fresh density sample this time: all used cells, or a random subset. Every
  // random number is a hash of (seed, cell), so the picks and the points do not depend on how
  // the work is split over the threads (the per-cell loops below are parallel: serial, they
  // were most of a refresh's own cost; bench_march BM_GridUpdate).
  const uint64_t pick_seed = mix_seeds(seed, 0x7069636bull), point_seed = mix_seeds(seed, 0x706f696eull);
  constexpr int64_t kSpan = int64_t(1) << 14;  // cells a pick task scans
  const int64_t n_spans = (n + kSpan - 1) / kSpan;
  auto for_picks = [&](int64_t sp, auto&& take) {
    for_cells(sp * kSpan, std::min(n, (sp + 1) * kSpan), [&](int64_t i, bool hid) {
      if (!hid && (fraction >= 1.0f || SplitMix64{pick_seed + uint64_t(i) * kSplitMixGamma}.uniform() < fraction))
        take(i);
    });
  };
  // Two passes over the spans, counting and then writing each span's picks at its offset: no
  // per-span lists to allocate and join.
  std::vector<int64_t> first(static_cast<size_t>(n_spans) + 1, 0);
  pool.parallel_for(n_spans, [&](int64_t b, int64_t e, int) {
    for (int64_t sp = b; sp < e; ++sp) {
      int64_t k = 0;
      for_picks(sp, [&](int64_t) { ++k; });
      first[size_t(sp) + 1] = k;
    }
  }, 1);
  for (int64_t sp = 0; sp < n_spans; ++sp) first[size_t(sp) + 1] += first[size_t(sp)];
  std::vector<int64_t> cells(static_cast<size_t>(first.back()));
  pool.parallel_for(n_spans, [&](int64_t b, int64_t e, int) {
    for (int64_t sp = b; sp < e; ++sp) {
      int64_t k = first[size_t(sp)];
      for_picks(sp, [&](int64_t i) { cells[size_t(k++)] = i; });
    }
  }, 1);
  // Candidates of this update: the training samples' densities seen since the last one (their
  // per-cell maximum, accumulate()) and the cells sampled now. kUnknown = no candidate.
  std::vector<float> fresh = m_seen.empty() ? std::vector<float>(size_t(n), kUnknown) : std::move(m_seen);
  m_seen.clear();
  // Evaluated in chunks so the callback sees batches big enough to parallelise.
  const int64_t chunk = int64_t(1) << 16;
  const int64_t m = int64_t(cells.size());
  std::vector<float> pos(static_cast<size_t>(chunk) * 3), sigma(static_cast<size_t>(chunk));
  for (int64_t begin = 0; begin < m; begin += chunk) {
    const int64_t count = std::min(chunk, m - begin);
    pool.parallel_for(count, [&](int64_t b, int64_t e, int) {
      for (int64_t k = b; k < e; ++k) {
        const int64_t cell = cells[size_t(begin + k)];
        int c, x, y, z;
        coords(cell, &c, &x, &y, &z);
        // Cell-local point in cascade c, mapped into the box: 0.5 + (q - 0.5) * 2^-c.
        const float inv = 1.0f / (float(m_res) * float(1 << c)), half = 0.5f - 0.5f / float(1 << c);
        SplitMix64 rng{point_seed + uint64_t(cell) * kSplitMixGamma};
        const float ux = rng.uniform_float(), uy = rng.uniform_float(), uz = rng.uniform_float();
        pos[size_t(k) * 3 + 0] = half + (float(x) + ux) * inv;
        pos[size_t(k) * 3 + 1] = half + (float(y) + uy) * inv;
        pos[size_t(k) * 3 + 2] = half + (float(z) + uz) * inv;
      }
    }, 4096);
    density(pos.data(), count, sigma.data());
    // The cells are distinct: each task writes its own.
    pool.parallel_for(count, [&](int64_t b, int64_t e, int) {
      for (int64_t k = b; k < e; ++k) {
        float s = sigma[size_t(k)];
        if (!std::isfinite(s) || s < 0) s = s > 0 ? 1e30f : 0.0f;
        float& f = fresh[size_t(cells[size_t(begin + k)])];
        f = std::max(f, std::min(s * step, 1e6f));
      }
    }, 4096);
  }
  // value = max(value * decay, candidate); a cell never measured stays unknown (and occupied)
  // until its first candidate, which it takes as it is.
  pool.parallel_for(n, [&](int64_t b, int64_t e, int) {
    for (int64_t i = b; i < e; ++i) {
      float& v = m_values[size_t(i)];
      const float c = fresh[size_t(i)];
      if (v == kUnknown)
        v = c;
      else
        v = std::max(v * decay, c);
    }
  }, 1 << 14);
  ++m_updates;
  rebuild_bits();
}

void OccupancyGrid::accumulate(const float* pos, const float* sigma, int64_t n, float step) {
  if (m_seen.empty()) m_seen.assign(size_t(cell_count()), kUnknown);
  // Per-cell maximum of non-negative floats: their bit patterns order as unsigned integers, and
  // kUnknown (negative) compares below every one of them as a signed integer; an atomic integer
  // maximum is independent of the order the threads arrive in.
  static_assert(sizeof(float) == sizeof(int32_t));
  ThreadPool::global().parallel_for(
      n,
      [&](int64_t b, int64_t e, int) {
        for (int64_t i = b; i < e; ++i) {
          const float x = pos[3 * i], y = pos[3 * i + 1], z = pos[3 * i + 2];
          if (!(x >= 0 && x <= 1 && y >= 0 && y <= 1 && z >= 0 && z <= 1)) continue;
          const int c = cascade_of(x, y, z);
          int cell[3];
          cell_of(x, y, z, c, cell);
          float s = sigma[i];
          if (!std::isfinite(s) || s < 0) s = s > 0 ? 1e30f : 0.0f;
          const float v = std::min(s * step, 1e6f);
          int32_t bits;
          std::memcpy(&bits, &v, 4);
          std::atomic_ref<int32_t> slot(*reinterpret_cast<int32_t*>(&m_seen[size_t(index(cell[0], cell[1], cell[2], c))]));
          int32_t cur = slot.load(std::memory_order_relaxed);
          while (cur < bits && !slot.compare_exchange_weak(cur, bits, std::memory_order_relaxed)) {
          }
        }
      },
      4096);
}

void OccupancyGrid::rebuild_bits() {
  // In spans of 64-cell words: each task sums its span (added up in span order, so the mean
  // does not depend on the thread count) and then sets its own words.
  const int64_t n = cell_count();
  const int64_t n_words = int64_t(m_bits.size());
  constexpr int64_t kWords = 512;  // words a task takes
  const int64_t n_spans = (n_words + kWords - 1) / kWords;
  ThreadPool& pool = ThreadPool::global();
  std::vector<double> sums(static_cast<size_t>(n_spans), 0.0);
  std::vector<int64_t> used(static_cast<size_t>(n_spans), 0);
  auto cells_of = [&](int64_t sp, int64_t* lo, int64_t* hi) {
    *lo = std::min(n, sp * kWords * 64);
    *hi = std::min(n, (sp + 1) * kWords * 64);
  };
  pool.parallel_for(n_spans, [&](int64_t b, int64_t e, int) {
    for (int64_t sp = b; sp < e; ++sp) {
      int64_t lo, hi;
      cells_of(sp, &lo, &hi);
      double sum = 0;
      int64_t k = 0;
      for_cells(lo, hi, [&](int64_t i, bool hid) {
        if (!hid && m_values[size_t(i)] != kUnknown) {
          sum += m_values[size_t(i)];
          ++k;
        }
      });
      sums[size_t(sp)] = sum;
      used[size_t(sp)] = k;
    }
  }, 1);
  double sum = 0;
  int64_t n_used = 0;
  for (int64_t sp = 0; sp < n_spans; ++sp) {
    sum += sums[size_t(sp)];
    n_used += used[size_t(sp)];
  }
  const double mean = sum / double(std::max<int64_t>(1, n_used));
  m_threshold = static_cast<float>(std::min<double>(m_cap, mean));
  std::vector<uint8_t> any_in(static_cast<size_t>(n_spans), 0);
  pool.parallel_for(n_spans, [&](int64_t b, int64_t e, int) {
    for (int64_t sp = b; sp < e; ++sp) {
      int64_t lo, hi;
      cells_of(sp, &lo, &hi);
      std::fill(m_bits.begin() + sp * kWords, m_bits.begin() + std::min(n_words, (sp + 1) * kWords), 0);
      bool any = false;
      for_cells(lo, hi, [&](int64_t i, bool hid) {
        if (!hid && (m_values[size_t(i)] > m_threshold || m_values[size_t(i)] == kUnknown)) {
          m_bits[size_t(i >> 6)] |= uint64_t(1) << (i & 63);
          any = true;
        }
      });
      any_in[size_t(sp)] = any;
    }
  }, 1);
  // A grid whose every value equals the mean (e.g. all zero) would be empty: keep it all
  // occupied instead, so training can never lock itself out of the scene.
  if (std::none_of(any_in.begin(), any_in.end(), [](uint8_t a) { return a != 0; })) {
    fill(true);
    return;
  }
  rebuild_blocks();
}

bool OccupancyGrid::occupied(float x, float y, float z) const {
  if (!(x >= 0 && x < 1 && y >= 0 && y < 1 && z >= 0 && z < 1)) return false;
  const int c = cascade_of(x, y, z);
  int cell[3];
  cell_of(x, y, z, c, cell);
  return occupied_cell(cell[0], cell[1], cell[2], c);
}

double OccupancyGrid::occupied_fraction() const {
  if (m_cascades == 1) {
    int64_t c = 0;
    for (uint64_t b : m_bits) c += __builtin_popcountll(b);
    // Bits past cell_count() in the last word are never set by rebuild_bits but are by fill().
    c = std::min(c, cell_count());
    return double(c) / double(cell_count());
  }
  double volume = 0;
  for (int c = 0; c < m_cascades; ++c) {
    const double cell_volume = std::pow(1.0 / (double(m_res) * double(1 << c)), 3);
    for (int z = 0; z < m_res; ++z)
      for (int y = 0; y < m_res; ++y)
        for (int x = 0; x < m_res; ++x)
          if (occupied_cell(x, y, z, c) && !hidden(x, y, z, c)) volume += cell_volume;
  }
  return volume;
}

int OccupancyGrid::march(const float o[3], const float d[3], float t0, float t1, float dt, float jitter,
                         int max_samples, float* t_out, float cone) const {
  int count = 0;
  if (!(t1 > t0) || !(dt > 0)) return 0;
  if (m_cascades == 1 && cone <= 0.0f) return march_single(o, d, t0, t1, dt, jitter, max_samples, t_out);
  // Step at t: fixed, or cone stepping outside the innermost cascade.
  auto step_at = [&](float t) {
    if (cone <= 0.0f) return dt;
    const int k = cascade_of(o[0] + t * d[0], o[1] + t * d[1], o[2] + t * d[2]);
    if (k + 1 >= m_cascades) return dt;
    return std::clamp(t * cone, dt, dt * float(1 << (m_cascades - 1 - k)));
  };
  float t = t0 + jitter * step_at(t0);
  while (t < t1 && count < max_samples) {
    const float h = step_at(t);
    const float tm = t + 0.5f * h;
    const float p[3] = {o[0] + tm * d[0], o[1] + tm * d[1], o[2] + tm * d[2]};
    const int k = m_cascades == 1 ? 0 : cascade_of(p[0], p[1], p[2]);
    int c[3];
    cell_of(p[0], p[1], p[2], k, c);
    if (occupied_cell(c[0], c[1], c[2], k)) {
      t_out[2 * count] = t;
      t_out[2 * count + 1] = std::min(t + h, t1);
      ++count;
      t += h;
      continue;
    }
    if (hidden(c[0], c[1], c[2], k)) {
      // A midpoint on a cascade's boundary rounded into the cell under the finer cascade: this
      // sample is empty, the next is in the finer cascade (jumping this coarse cell would skip
      // the finer cascade's first cells).
      t += h;
      continue;
    }
    // Where the ray leaves this cell, or when its block is empty the cube of blocks around it
    // that block_distance() says is empty (faces of cascade k's cells in box units; the cube
    // never reaches into the part of cascade k hidden under cascade k + 1).
    const int dist = block_distance(c[0], c[1], c[2], k);
    const float cells = float(m_res) * float(1 << k), lo = 0.5f - 0.5f / float(1 << k);
    float t_exit = std::numeric_limits<float>::infinity();
    for (int a = 0; a < 3; ++a) {
      // The lowest cell of the span along this axis, and the one past it.
      const int first = dist > 0 ? std::max(0, (c[a] / kBlock - (dist - 1)) * kBlock) : c[a];
      const int past = dist > 0 ? std::min(m_res, (c[a] / kBlock + dist) * kBlock) : c[a] + 1;
      if (d[a] > 0)
        t_exit = std::min(t_exit, tm + (lo + float(past) / cells - p[a]) / d[a]);
      else if (d[a] < 0)
        t_exit = std::min(t_exit, tm + (lo + float(first) / cells - p[a]) / d[a]);
    }
    if (!std::isfinite(t_exit)) break;
    if (cone <= 0.0f) {
      // Stay on the step lattice t0 + jitter*dt + k*dt.
      const float steps = std::ceil((t_exit - 0.5f * dt - t) / dt);
      t += std::max(1.0f, steps) * dt;
    } else {
      t = std::max(t_exit, t + 1e-3f * h);
    }
  }
  return count;
}

// One cascade, a fixed step: a 3D-DDA walk over the cells the ray crosses (Amanatides and Woo
// 1987), so an empty cell costs a bit test and a comparison, where march()'s general loop pays
// three divisions and a rounding per empty cell (measured: most of a training step's march time,
// bench/bench_march). Sample k of the lattice, [base + k dt, base + (k + 1) dt] with base = t0 +
// jitter dt, is emitted when its midpoint lies in an occupied cell, as in march(); the cube of
// empty blocks block_distance() finds around the ray is left in one jump, re-entering the walk
// at the next midpoint past it.
int OccupancyGrid::march_single(const float o[3], const float d[3], float t0, float t1, float dt, float jitter,
                                int max_samples, float* t_out) const {
  const float res = float(m_res), inv_res = 1.0f / res, inv_dt = 1.0f / dt;
  float inv_d[3];
  int step[3];
  for (int a = 0; a < 3; ++a) {
    step[a] = d[a] > 0 ? 1 : (d[a] < 0 ? -1 : 0);
    inv_d[a] = step[a] != 0 ? 1.0f / d[a] : 0.0f;
  }
  // Where the ray leaves the cube of blocks within `reach` blocks of cell c's block.
  auto exit_cube = [&](const int c[3], int reach) {
    float t = std::numeric_limits<float>::infinity();
    for (int a = 0; a < 3; ++a) {
      if (step[a] == 0) continue;
      const int b = c[a] / kBlock + (step[a] > 0 ? reach + 1 : -reach);
      const float face = float(std::clamp(b * kBlock, 0, m_res)) * inv_res;
      t = std::min(t, (face - o[a]) * inv_d[a]);
    }
    return t;
  };
  // Sample k from the anchor is [anchor + k dt, anchor + (k + 1) dt]. The anchor moves to the
  // end of each emitted sample and the walk re-enters from there, so a march resumed at that end
  // (the training march's next round: t0 = the end, jitter 0) repeats this one exactly.
  float anchor = t0 + jitter * dt;
  int64_t k = 0;           // the next lattice sample after the anchor
  int64_t last_jump = -1;  // the sample the last block jump resumed at
  bool entering = false;   // k is the first sample of an occupied cell the walk reached
  int count = 0;
  while (count < max_samples) {
    // (Re-)enter the walk at sample k's midpoint.
    const float tk = anchor + float(k) * dt;
    if (!(tk < t1)) break;
    const float tm = tk + 0.5f * dt;
    int c[3];
    float t_next[3];  // where the walk crosses the next face along each axis
    for (int a = 0; a < 3; ++a) {
      c[a] = std::clamp(int((o[a] + tm * d[a]) * res), 0, m_res - 1);
      t_next[a] = step[a] == 0 ? std::numeric_limits<float>::infinity()
                               : (float(step[a] > 0 ? c[a] + 1 : c[a]) * inv_res - o[a]) * inv_d[a];
    }
    // (A sample the walk placed in an occupied cell belongs to it even when rounding puts its
    // midpoint a hair before the cell's face.)
    if (entering || occupied_cell(c[0], c[1], c[2])) {
      entering = false;
      t_out[2 * count] = tk;
      t_out[2 * count + 1] = std::min(tk + dt, t1);
      ++count;
      anchor = tk + dt;
      k = 0;
      last_jump = -1;
      continue;
    }
    for (;;) {
      const int axis = t_next[0] < t_next[1] ? (t_next[0] < t_next[2] ? 0 : 2) : (t_next[1] < t_next[2] ? 1 : 2);
      const float t_exit = t_next[axis];
      if (const int dist = block_distance(c[0], c[1], c[2], 0); dist > 0) {
        // Every block less than `dist` blocks away (chessboard) is empty: leave that cube of
        // blocks whole and resume at the first midpoint past its exit.
        const float tb = exit_cube(c, dist - 1);
        if (!(tb < t1)) return count;
        // Each jump moves strictly forward, even when rounding re-enters the same block.
        last_jump = std::max(last_jump + 1, int64_t(std::ceil((tb - anchor) * inv_dt - 0.5f)));
        k = std::max(k, last_jump);
        break;
      }
      // The next cell along the ray; an occupied one is entered at the first sample whose
      // midpoint lies in it (at or after its entry t_exit), never one already passed.
      c[axis] += step[axis];
      if (c[axis] < 0 || c[axis] >= m_res || !(t_exit < t1)) return count;
      t_next[axis] = (float(step[axis] > 0 ? c[axis] + 1 : c[axis]) * inv_res - o[axis]) * inv_d[axis];
      if (occupied_cell(c[0], c[1], c[2])) {
        int64_t first = int64_t(std::ceil((t_exit - anchor) * inv_dt - 0.5f));
        while (first > k && anchor + (float(first) - 0.5f) * dt >= t_exit) --first;
        while (anchor + (float(first) + 0.5f) * dt < t_exit) ++first;
        first = std::max(k, first);
        // A cell the ray only grazes may hold no midpoint: then walk on.
        if (anchor + (float(first) + 0.5f) * dt < std::min({t_next[0], t_next[1], t_next[2]})) {
          k = first;
          entering = true;
          break;
        }
      }
    }
  }
  return count;
}

}  // namespace pleno
