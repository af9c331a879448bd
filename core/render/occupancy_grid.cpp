#include "core/render/occupancy_grid.h"

#include <algorithm>
#include <atomic>
#include <cstring>
#include <cmath>
#include <limits>

#if defined(__AVX512F__)
#include <immintrin.h>
#endif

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
  rebuild_distances();
}

void OccupancyGrid::rebuild_distances() {
  // One cascade's march jumps by cell distances (march_single), several cascades' by block
  // distances (march()'s general loop; without them, with one cascade and cone stepping, it
  // walks cell by cell).
  if (m_cascades == 1) {
    m_block_dist.clear();
    rebuild_cell_distances();
  } else {
    m_cell_dist.clear();
    rebuild_blocks();
  }
}

namespace {

// out[x] = min(a[x], b[x] + add), the sum saturating at 255 (a distance not yet reached), for x
// in [0, n). Written for the compiler to vectorise. out may be a (each element is read before it
// is written), never b: only b is __restrict (a restrict-qualified out would promise that a
// never reaches what out writes).
void min_plus(uint8_t* out, const uint8_t* a, const uint8_t* __restrict b, int n, int add) {
  for (int x = 0; x < n; ++x) out[x] = uint8_t(std::min<int>(a[x], std::min(int(b[x]) + add, 255)));
}

}  // namespace

void OccupancyGrid::rebuild_cell_distances() {
  const int r = m_res;
  // 3 bytes past the last cell for the vector walk's 4-byte lookups (never a distance).
  m_cell_dist.assign(size_t(cells_per_cascade()) + 3, 255);
  uint8_t* dist = m_cell_dist.data();
  // 0 where occupied, 255 elsewhere: a word of bits at a time.
  const int64_t n = cells_per_cascade();
  ThreadPool::global().parallel_for((n + 63) / 64, [&](int64_t b, int64_t e, int) {
    for (int64_t w = b; w < e; ++w) {
      const uint64_t word = m_bits[size_t(w)];
      uint8_t* out = dist + 64 * w;
      if (64 * w + 64 <= n) {
#if defined(__AVX512BW__)
        _mm512_storeu_si512(out, _mm512_movm_epi8(~word));
#else
        for (int k = 0; k < 64; ++k) out[k] = uint8_t(((word >> k) & 1) - 1);
#endif
      } else {
        for (int64_t k = 0; 64 * w + k < n; ++k) out[k] = uint8_t(((word >> k) & 1) - 1);
      }
    }
  }, 1024);
  // The two-pass chamfer transform with unit weights over the 26 neighbours (exact for the L-inf
  // metric), a row of cells at a time: the 12 neighbours in rows the pass has finished, then
  // the cells before each along the row (a log-step scan: x - 1, x - 2, x - 4, ... of what the
  // previous round found, which together reach every earlier cell of the row). Each row lies
  // between two pads of 255 cells, so that shifted reads need no bounds.
  const int pad = r;
  std::vector<uint8_t> buf_a(size_t(3 * r), 255), buf_b(size_t(3 * r), 255), near(size_t(3 * r), 255);
  uint8_t *cur = buf_a.data() + pad, *nxt = buf_b.data() + pad, *m = near.data() + pad;
  for (int pass = 0; pass < 2; ++pass) {
    const int s = pass == 0 ? 1 : -1;  // forward raster order, then backward
    for (int zi = 0; zi < r; ++zi)
      for (int yi = 0; yi < r; ++yi) {
        const int z = pass == 0 ? zi : r - 1 - zi, y = pass == 0 ? yi : r - 1 - yi;
        uint8_t* row = dist + (size_t(z) * r + y) * r;
        // The finished rows beside this one: (z, y - s) and (z - s, y - 1 .. y + 1).
        std::fill(m, m + r, uint8_t(255));
        const int rows[4][2] = {{z, y - s}, {z - s, y - 1}, {z - s, y}, {z - s, y + 1}};
        for (const auto& zy : rows)
          if (zy[0] >= 0 && zy[0] < r && zy[1] >= 0 && zy[1] < r)
            min_plus(m, m, dist + (size_t(zy[0]) * r + zy[1]) * r, r, 0);
        // Their cells at x - 1, x and x + 1 are one step from cell x.
        min_plus(cur, row, m, r, 1);
        min_plus(cur, cur, m - 1, r, 1);
        min_plus(cur, cur, m + 1, r, 1);
        // Along the row, in the pass's direction.
        for (int shift = 1; shift < r && shift < 255; shift *= 2) {
          min_plus(nxt, cur, cur - s * shift, r, shift);
          std::swap(cur, nxt);
        }
        std::copy_n(cur, r, row);
      }
  }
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
  // A cell is picked when its hash's top 53 bits, as a fraction of 2^53, are below `fraction`
  // (an integer comparison, exact). One pass writes the picks as bits, a 64-cell word at a time,
  // and counts each span's; a second lists the cells of each span at its offset.
  const bool all = fraction >= 1.0f;
  const uint64_t limit = all || !(fraction > 0.0f) ? 0 : uint64_t(std::ceil(double(fraction) * 0x1.0p53));
  const int64_t n_words = (n + 63) / 64;
  constexpr int64_t kSpanWords = 256;  // words a task takes
  const int64_t n_spans = (n_words + kSpanWords - 1) / kSpanWords;
  std::vector<uint64_t> picked(static_cast<size_t>(n_words));
  std::vector<int64_t> first(static_cast<size_t>(n_spans) + 1, 0);
  pool.parallel_for(n_spans, [&](int64_t b, int64_t e, int) {
    for (int64_t sp = b; sp < e; ++sp) {
      int64_t count = 0;
      for (int64_t w = sp * kSpanWords; w < std::min(n_words, (sp + 1) * kSpanWords); ++w) {
        const int64_t lo = 64 * w, hi = std::min(n, lo + 64);
        uint64_t word = 0;
        if (all) {
          word = hi - lo == 64 ? ~uint64_t(0) : (uint64_t(1) << (hi - lo)) - 1;
        } else {
          for (int64_t i = lo; i < hi; ++i)
            word |= uint64_t((splitmix64(pick_seed + uint64_t(i) * kSplitMixGamma) >> 11) < limit) << (i - lo);
        }
        if (m_cascades > 1)
          for_cells(lo, hi, [&](int64_t i, bool hid) {
            if (hid) word &= ~(uint64_t(1) << (i - lo));
          });
        picked[size_t(w)] = word;
        count += __builtin_popcountll(word);
      }
      first[size_t(sp) + 1] = count;
    }
  }, 1);
  for (int64_t sp = 0; sp < n_spans; ++sp) first[size_t(sp) + 1] += first[size_t(sp)];
  std::vector<int64_t> cells(static_cast<size_t>(first.back()));
  pool.parallel_for(n_spans, [&](int64_t b, int64_t e, int) {
    for (int64_t sp = b; sp < e; ++sp) {
      int64_t k = first[size_t(sp)];
      for (int64_t w = sp * kSpanWords; w < std::min(n_words, (sp + 1) * kSpanWords); ++w)
        for (uint64_t word = picked[size_t(w)]; word != 0; word &= word - 1)
          cells[size_t(k++)] = 64 * w + __builtin_ctzll(word);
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
  rebuild_distances();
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

namespace {

// One ray's march with one cascade and a fixed step, as a walk over the sample lattice: sample k
// after the anchor, [anchor + k dt, anchor + (k + 1) dt], is emitted when its midpoint lies in an
// occupied cell. Otherwise every cell nearer than the cell distance field says is empty: the walk
// leaves that cube of cells in one jump and resumes at the first midpoint past it. The anchor
// moves to the end of each emitted sample, so a march resumed at that end (the training march's
// next round: t0 = the end, jitter 0) repeats this one exactly. Its multiply-adds are explicit
// fmas, as march_lanes' vector ones, so the two give the same floats.
struct LatticeWalk {
  float o[3], d[3], inv_d[3];
  int sign[3];  // of d
  float anchor = 0, t1 = 0;
  int64_t k = 0;  // the next lattice sample after the anchor
  int count = 0, max_samples = 0;
  float* t_out = nullptr;
  // The located sample (locate()): its start, cell and index in the cell distances.
  float tk = 0;
  int c[3] = {0, 0, 0};
  size_t at = 0;

  LatticeWalk() = default;
  LatticeWalk(const float o_[3], const float d_[3], float t0, float t1_, float dt, float jitter, int max_samples_,
              float* t_out_)
      : anchor(std::fma(jitter, dt, t0)), t1(t1_), max_samples(max_samples_), t_out(t_out_) {
    for (int a = 0; a < 3; ++a) {
      o[a] = o_[a];
      d[a] = d_[a];
      sign[a] = d[a] > 0 ? 1 : (d[a] < 0 ? -1 : 0);
      inv_d[a] = sign[a] != 0 ? 1.0f / d[a] : 0.0f;
    }
  }

  // The next sample: false when the walk is done, else its cell, whose distance is prefetched
  // (march_many's other walks take their turns before visit() reads it). dist: [res^3] cell
  // distances.
  bool locate(const uint8_t* dist, int res, float dt) {
    if (count >= max_samples) return false;
    tk = std::fma(float(k), dt, anchor);
    if (!(tk < t1)) return false;
    const float tm = tk + 0.5f * dt, fres = float(res);
    for (int a = 0; a < 3; ++a) c[a] = std::clamp(int(std::fma(tm, d[a], o[a]) * fres), 0, res - 1);
    at = (size_t(c[2]) * size_t(res) + size_t(c[1])) * size_t(res) + size_t(c[0]);
    __builtin_prefetch(dist + at);
    return true;
  }

  // The located sample: emitted, or the walk jumps past the cube of empty cells around it.
  // False when the walk is done.
  bool visit(const uint8_t* dist, int res, float dt, float inv_dt) {
    const int reach = dist[at];
    if (reach == 0) {
      t_out[2 * count] = tk;
      t_out[2 * count + 1] = std::min(tk + dt, t1);
      ++count;
      anchor = tk + dt;
      k = 0;
      return true;
    }
    // Where the ray leaves the cube of cells within reach - 1 of cell c (clipped to the grid).
    const float inv_res = 1.0f / float(res);
    float t_exit = std::numeric_limits<float>::infinity();
    for (int a = 0; a < 3; ++a) {
      if (sign[a] == 0) continue;
      const int face = sign[a] > 0 ? std::min(c[a] + reach, res) : std::max(c[a] - reach + 1, 0);
      t_exit = std::min(t_exit, std::fma(float(face), inv_res, -o[a]) * inv_d[a]);
    }
    if (!(t_exit < t1)) return false;
    // The first midpoint at or past the exit; always forward, even when rounding says otherwise.
    // At most 2^30 lattice steps from the anchor (beyond that a float t no longer resolves them).
    k = std::max(k + 1, int64_t(std::min(std::ceil(std::fma(t_exit - anchor, inv_dt, -0.5f)), float(1 << 30))));
    return true;
  }
};

#if defined(__AVX512F__)
// LatticeWalk's walk, sixteen rays at a time in the lanes of AVX-512 vectors (a finished lane
// takes the next ray): the lanes' cell-distance lookups are one gather, so sixteen cache misses
// are in flight where the scalar walks kept four, and a step's arithmetic is one instruction for
// all of them. LatticeWalk's rules in its float operations (the same fused multiply-adds), so
// march() and march_many() give the same samples. dist must be readable 3 bytes past its last
// cell (a lane's lookup reads 4 bytes).
void march_lanes(const OccupancyGrid::MarchRay* rays, int64_t n, float dt, const uint8_t* dist, int res) {
  constexpr int L = 16;
  // Two groups of lanes in turn: while one group's lookups are on their way (prefetched when its
  // last step located them), the other group steps (bench_march below: 3.4 -> 2.8 ms with two,
  // 2.9 with three or four).
  struct Group {
    alignas(64) float o[3][L], d[3][L], inv_d[3][L], anchor[L], t_end[L], tk[L], tk_out[L], te_out[L];
    alignas(64) int32_t k[L], count[L], max_count[L], c[3][L], at[L];
    float* t_out[L];
    int* count_out[L];
    __mmask16 live = 0, valid = 0, positive[3] = {0, 0, 0}, zero[3] = {0, 0, 0};
  };
  constexpr int G = 2;
  Group groups[G];
  int64_t next = 0;
  // The next ray with an interval into lane l of group q (its walk starts at its jittered first
  // sample); false when none is left.
  auto admit = [&](Group& q, int l) {
    const __mmask16 bit = __mmask16(1u << l);
    for (; next < n; ++next) {
      const OccupancyGrid::MarchRay& r = rays[next];
      *r.count = 0;
      if (!(r.t1 > r.t0)) continue;
      for (int a = 0; a < 3; ++a) {
        q.o[a][l] = r.o[a];
        q.d[a][l] = r.d[a];
        q.inv_d[a][l] = r.d[a] != 0.0f ? 1.0f / r.d[a] : 0.0f;
        q.positive[a] = r.d[a] > 0.0f ? __mmask16(q.positive[a] | bit) : __mmask16(q.positive[a] & ~bit);
        q.zero[a] = r.d[a] == 0.0f ? __mmask16(q.zero[a] | bit) : __mmask16(q.zero[a] & ~bit);
      }
      q.anchor[l] = std::fma(r.jitter, dt, r.t0);
      q.t_end[l] = r.t1;
      q.k[l] = 0;
      q.count[l] = 0;
      q.max_count[l] = r.max_samples;
      q.t_out[l] = r.t_out;
      q.count_out[l] = r.count;
      ++next;
      return true;
    }
    return false;
  };
  const __m512 vdt = _mm512_set1_ps(dt), vhalf = _mm512_set1_ps(0.5f * dt), vres_f = _mm512_set1_ps(float(res)),
               vinv_res = _mm512_set1_ps(1.0f / float(res)), vinv_dt = _mm512_set1_ps(1.0f / dt),
               vinf = _mm512_set1_ps(std::numeric_limits<float>::infinity()), vpoint5 = _mm512_set1_ps(0.5f),
               vk_cap = _mm512_set1_ps(float(1 << 30));
  const __m512i vres = _mm512_set1_epi32(res), vres1 = _mm512_set1_epi32(res - 1), vzero = _mm512_setzero_si512(),
                vone = _mm512_set1_epi32(1), vbyte = _mm512_set1_epi32(0xFF);
  // Each live walk's next sample (LatticeWalk::locate): valid unless past the interval or the
  // count; its cell, whose distance is prefetched.
  auto locate = [&](Group& q) {
    const __m512 tk = _mm512_fmadd_ps(_mm512_cvtepi32_ps(_mm512_load_si512(q.k)), vdt, _mm512_load_ps(q.anchor));
    q.valid = _mm512_mask_cmplt_epi32_mask(q.live, _mm512_load_si512(q.count), _mm512_load_si512(q.max_count)) &
              _mm512_cmp_ps_mask(tk, _mm512_load_ps(q.t_end), _CMP_LT_OQ);
    const __m512 tm = _mm512_add_ps(tk, vhalf);
    __m512i c[3];
    for (int a = 0; a < 3; ++a) {
      const __m512 p = _mm512_mul_ps(_mm512_fmadd_ps(tm, _mm512_load_ps(q.d[a]), _mm512_load_ps(q.o[a])), vres_f);
      c[a] = _mm512_min_epi32(_mm512_max_epi32(_mm512_cvttps_epi32(p), vzero), vres1);
      _mm512_store_si512(q.c[a], c[a]);
    }
    _mm512_store_ps(q.tk, tk);
    _mm512_store_si512(
        q.at, _mm512_add_epi32(_mm512_mullo_epi32(_mm512_add_epi32(_mm512_mullo_epi32(c[2], vres), c[1]), vres), c[0]));
    for (unsigned m = q.valid; m != 0; m &= m - 1) __builtin_prefetch(dist + q.at[__builtin_ctz(m)]);
  };
  for (Group& q : groups) {
    for (int l = 0; l < L && admit(q, l); ++l) q.live = __mmask16(q.live | (1u << l));
    locate(q);
  }
  auto any_live = [&] {
    for (const Group& q : groups)
      if (q.live) return true;
    return false;
  };
  while (any_live()) {
    for (Group& q : groups) {
      if (!q.live) continue;
      const __m512 vanchor = _mm512_load_ps(q.anchor), vt_end = _mm512_load_ps(q.t_end), tk = _mm512_load_ps(q.tk);
      __m512i vk = _mm512_load_si512(q.k), vcount = _mm512_load_si512(q.count);
      const __mmask16 valid = q.valid;
      const __m512i reach =
          _mm512_and_si512(_mm512_mask_i32gather_epi32(vzero, valid, _mm512_load_si512(q.at), dist, 1), vbyte);
      // Occupied: the sample is emitted and the lattice restarts at its end (LatticeWalk::visit).
      const __mmask16 emit = _mm512_mask_cmpeq_epi32_mask(valid, reach, vzero);
      __m512 new_anchor = vanchor;
      if (emit) {
        const __m512 t_next = _mm512_add_ps(tk, vdt);
        _mm512_store_ps(q.tk_out, tk);
        _mm512_store_ps(q.te_out, _mm512_min_ps(t_next, vt_end));
        for (unsigned m = emit; m != 0; m &= m - 1) {
          const int l = __builtin_ctz(m);
          q.t_out[l][2 * q.count[l]] = q.tk_out[l];
          q.t_out[l][2 * q.count[l] + 1] = q.te_out[l];
        }
        vcount = _mm512_mask_add_epi32(vcount, emit, vcount, vone);
        new_anchor = _mm512_mask_mov_ps(vanchor, emit, t_next);
        vk = _mm512_mask_mov_epi32(vk, emit, vzero);
      }
      // Empty: leave the cube of cells within reach - 1 of the sample's cell, resuming at the
      // first midpoint past it; done when the exit is past the interval.
      const __mmask16 jump = valid & ~emit;
      __mmask16 finished = q.live & ~valid;
      if (jump) {
        __m512 t_exit = vinf;
        for (int a = 0; a < 3; ++a) {
          const __m512i c = _mm512_load_si512(q.c[a]);
          const __m512i up = _mm512_min_epi32(_mm512_add_epi32(c, reach), vres);
          const __m512i down = _mm512_max_epi32(_mm512_add_epi32(_mm512_sub_epi32(c, reach), vone), vzero);
          const __m512i face = _mm512_mask_mov_epi32(down, q.positive[a], up);
          const __m512 t = _mm512_mul_ps(_mm512_fmsub_ps(_mm512_cvtepi32_ps(face), vinv_res, _mm512_load_ps(q.o[a])),
                                         _mm512_load_ps(q.inv_d[a]));
          t_exit = _mm512_min_ps(t_exit, _mm512_mask_mov_ps(t, q.zero[a], vinf));
        }
        const __mmask16 inside = _mm512_mask_cmp_ps_mask(jump, t_exit, vt_end, _CMP_LT_OQ);
        finished |= jump & ~inside;
        // At most 2^30 lattice steps a ray (beyond that a float t no longer resolves them).
        const __m512 steps = _mm512_min_ps(
            _mm512_roundscale_ps(_mm512_fmsub_ps(_mm512_sub_ps(t_exit, vanchor), vinv_dt, vpoint5),
                                 _MM_FROUND_TO_POS_INF | _MM_FROUND_NO_EXC),
            vk_cap);
        vk = _mm512_mask_max_epi32(vk, inside, _mm512_add_epi32(vk, vone), _mm512_cvtps_epi32(steps));
      }
      _mm512_store_ps(q.anchor, new_anchor);
      _mm512_store_si512(q.k, vk);
      _mm512_store_si512(q.count, vcount);
      for (unsigned m = finished; m != 0; m &= m - 1) {
        const int l = __builtin_ctz(m);
        *q.count_out[l] = q.count[l];
        if (!admit(q, l)) q.live = __mmask16(q.live & ~(1u << l));
      }
      locate(q);
    }
  }
}
#endif

}  // namespace

int OccupancyGrid::march_single(const float o[3], const float d[3], float t0, float t1, float dt, float jitter,
                                int max_samples, float* t_out) const {
  LatticeWalk w(o, d, t0, t1, dt, jitter, max_samples, t_out);
  const float inv_dt = 1.0f / dt;
  const uint8_t* dist = m_cell_dist.data();
  if (w.locate(dist, m_res, dt))
    while (w.visit(dist, m_res, dt, inv_dt) && w.locate(dist, m_res, dt)) {
    }
  return w.count;
}

void OccupancyGrid::march_many(const MarchRay* rays, int64_t n, float dt, float cone) const {
  if (m_cascades != 1 || cone > 0.0f || !(dt > 0)) {
    for (int64_t i = 0; i < n; ++i) {
      const MarchRay& r = rays[i];
      *r.count = march(r.o, r.d, r.t0, r.t1, dt, r.jitter, r.max_samples, r.t_out, cone);
    }
    return;
  }
#if defined(__AVX512F__)
  // (bench_march on a trained lego_half grid, one thread, 32k rays of at most 4 samples: 10.2 ms
  // with four scalar walks side by side, 2.8 ms in vector lanes; whole rays 19.7 -> 5.3 ms.)
  march_lanes(rays, n, dt, m_cell_dist.data(), m_res);
#else
  // kWalks walks side by side, a step of each in turn; a finished walk's place takes the next ray.
  // (bench_march on a trained lego_half grid, one thread, 4 samples a ray as the training march's
  // first round: 25.8 ms one walk at a time, 16.0 two, 12.1 four; with each walk's next distance
  // prefetched, 10.4 at four and no faster at eight or sixteen. Whole rays: 19.8 ms at four.)
  constexpr int kWalks = 4;
  LatticeWalk walks[kWalks];
  int64_t owner[kWalks];
  int live = 0;
  int64_t next = 0;
  // The next ray with something to march into slot `at`; false when none is left.
  auto admit = [&](int at) {
    for (; next < n; ++next) {
      const MarchRay& r = rays[next];
      *r.count = 0;
      walks[at] = LatticeWalk(r.o, r.d, r.t0, r.t1, dt, r.jitter, r.max_samples, r.t_out);
      if (r.t1 > r.t0 && walks[at].locate(m_cell_dist.data(), m_res, dt)) {
        owner[at] = next++;
        return true;
      }
    }
    return false;
  };
  while (live < kWalks && admit(live)) ++live;
  const float inv_dt = 1.0f / dt;
  const uint8_t* dist = m_cell_dist.data();
  while (live > 0) {
    for (int i = 0; i < live;) {
      if (walks[i].visit(dist, m_res, dt, inv_dt) && walks[i].locate(dist, m_res, dt)) {
        ++i;
        continue;
      }
      *rays[owner[i]].count = walks[i].count;
      if (!admit(i)) {
        --live;
        if (i < live) {
          walks[i] = walks[live];
          owner[i] = owner[live];
        }
      }
    }
  }
#endif
}

}  // namespace pleno
