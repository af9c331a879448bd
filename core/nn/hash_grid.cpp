#include "core/nn/hash_grid.h"

#include <algorithm>
#include <cmath>
#include <cstring>

#include "core/nn/encoding_config.h"
#include "core/util/random.h"
#include "core/util/thread_pool.h"

namespace pleno {

namespace {

constexpr uint32_t kPrimes[3] = {1u, 2654435761u, 805459861u};
constexpr int kMaxResolution = 1 << 20;
constexpr int kBlock = 64;  // points per block: index/weight buffers of one level stay in L1

// One level as the fp32 kernels see it.
struct LevelView {
  float scale = 0;          // N_l
  int max_cell = 0;         // N_l - 1
  uint32_t stride[3] = {};  // dense: 1, N+1, (N+1)^2; hashed: the primes
  uint32_t mask = 0;        // hashed: n_entries - 1
  bool hashed = false;
  size_t offset = 0;  // param_offset (floats)
};

// Corner indices (rows within the level) and d-linear weights of a block of points, SoA:
// idx[k][i], w[k][i] for corner k (bit j of k set = upper vertex along axis j), and the
// fractional positions frac[j][i] (for d_x).
template <int D>
struct Corners {
  alignas(64) uint32_t idx[1 << D][kBlock];
  alignas(64) float w[1 << D][kBlock];
  alignas(64) float frac[D][kBlock];
};

// Clamp to [0, 1]; NaN -> 0, so a bad input can never index outside the table.
inline float clamp01(float v) {
  return v > 0.0f ? (v < 1.0f ? v : 1.0f) : 0.0f;
}

template <int D, bool kHashed>
inline void level_corners(const float* x, int nb, const LevelView& lv, Corners<D>& out) {
  for (int i = 0; i < nb; ++i) {
    uint32_t lo[D], hi[D];
    float f[D];
    for (int j = 0; j < D; ++j) {
      const float p = clamp01(x[i * D + j]) * lv.scale;
      const int c = std::min(static_cast<int>(p), lv.max_cell);
      f[j] = p - static_cast<float>(c);
      out.frac[j][i] = f[j];
      lo[j] = static_cast<uint32_t>(c) * lv.stride[j];
      hi[j] = kHashed ? static_cast<uint32_t>(c + 1) * lv.stride[j] : lo[j] + lv.stride[j];
    }
    for (int k = 0; k < (1 << D); ++k) {
      uint32_t id = 0;
      float w = 1.0f;
      for (int j = 0; j < D; ++j) {
        const bool up = (k >> j) & 1;
        const uint32_t v = up ? hi[j] : lo[j];
        id = kHashed ? (id ^ v) : (id + v);
        w *= up ? f[j] : 1.0f - f[j];
      }
      out.idx[k][i] = kHashed ? (id & lv.mask) : id;
      out.w[k][i] = w;
    }
  }
}

template <int D>
inline void compute_corners(const float* x, int nb, const LevelView& lv, Corners<D>& out) {
  if (lv.hashed)
    level_corners<D, true>(x, nb, lv, out);
  else
    level_corners<D, false>(x, nb, lv, out);
}

// Issues the misses of the next block's rows while the current block is gathered or scattered.
// Backward (kWrite): 105 -> 76 ms for 2^18 ray-ordered points on one core, level by level, at
// the 16 x 2 grid. Forward: nothing at 16 x 2 (its independent loads already kept the miss
// buffers busy), but +7% at the default 8 x 4 grid (bench_encoding Forward/pleno_rays/1, five
// interleaved pairs: 5.33 -> 5.70 M points per CPU-second). One corner per x-pair: corners k and
// k+1 differ only in the lowest coordinate and mostly share a 64-byte line.
template <int D, int F, bool kWrite>
inline void prefetch_rows(const float* table, int nb, const Corners<D>& c) {
  for (int k = 0; k < (1 << D); k += 2)
    for (int i = 0; i < nb; ++i) __builtin_prefetch(table + size_t(c.idx[k][i]) * F, kWrite ? 1 : 0, 3);
}

// y[i * y_stride + f] = sum_k w[k][i] table[idx[k][i] * F + f]. Plain loads: an AVX-512
// version with 64-bit gathers (8 rows per instruction for F = 2) measured no faster here
// (15.5 vs 15.6 M points/s on a cache-resident table, one core), so the scalar form stays.
template <int D, int F>
inline void gather_level(const float* table, int nb, const Corners<D>& c, float* y, int y_stride) {
  for (int i = 0; i < nb; ++i) {
    float acc[F] = {};
    for (int k = 0; k < (1 << D); ++k) {
      const float* row = table + size_t(c.idx[k][i]) * F;
      const float w = c.w[k][i];
      for (int f = 0; f < F; ++f) acc[f] += w * row[f];
    }
    for (int f = 0; f < F; ++f) y[i * y_stride + f] = acc[f];
  }
}

// grad[idx[k][i] * F + f] += w[k][i] g[i * g_stride + f], points in ascending order.
template <int D, int F>
inline void scatter_level(float* grad, int nb, const Corners<D>& c, const float* g, int g_stride) {
  if constexpr (F == 2 || F % 4 == 0) {
    // Whole rows as vector load-add-stores instead of scalar ones, which the compiler does not
    // form itself (a row may alias the gradient it adds): F = 2 measured 15% faster; F = 4 (the
    // default grid) was four scalar read-modify-writes a corner. Corner after corner as the
    // scalar loop, so colliding corners add in the same order: the same floats.
    constexpr int kLanes = F == 2 ? 2 : 4;
    typedef float vf __attribute__((vector_size(4 * kLanes)));
    for (int i = 0; i < nb; ++i) {
      vf gi[F / kLanes];
      std::memcpy(gi, g + i * g_stride, sizeof(float) * F);
      for (int k = 0; k < (1 << D); ++k) {
        float* row = grad + size_t(c.idx[k][i]) * F;
        const float w = c.w[k][i];
        for (int q = 0; q < F / kLanes; ++q) {
          vf r;
          std::memcpy(&r, row + q * kLanes, sizeof(vf));
          r += w * gi[q];
          std::memcpy(row + q * kLanes, &r, sizeof(vf));
        }
      }
    }
    return;
  }
  for (int i = 0; i < nb; ++i) {
    float gi[F];
    for (int f = 0; f < F; ++f) gi[f] = g[i * g_stride + f];
    for (int k = 0; k < (1 << D); ++k) {
      float* row = grad + size_t(c.idx[k][i]) * F;
      const float w = c.w[k][i];
      for (int f = 0; f < F; ++f) row[f] += w * gi[f];
    }
  }
}

// Levels `lv[0..n_lv)` over points [begin, end), level after level: one level's table (4 MB for
// T = 19, F = 2) stays cached while all points visit it, where a sweep of every level per block
// of points has all tables (~45 MB at the instant-ngp config) compete for the caches (measured
// 1.8-2.5x faster on 2^18 points; the output rows are written 8 bytes at a time instead, which
// costs less than the table misses it saves).
template <int D, int F>
void forward_range(const float* x, int64_t begin, int64_t end, const float* params, const LevelView* lv, int n_lv,
                   float* y, int n_out) {
  Corners<D> buf[2];  // this block's corners and the next one's, whose rows are prefetched
  for (int l = 0; l < n_lv; ++l) {
    const LevelView& L = lv[l];
    const float* table = params + L.offset;
    compute_corners<D>(x + begin * D, int(std::min<int64_t>(kBlock, end - begin)), L, buf[0]);
    int cur = 0;
    for (int64_t b = begin; b < end; b += kBlock) {
      const int nb = static_cast<int>(std::min<int64_t>(kBlock, end - b));
      if (b + kBlock < end) {
        const int nb2 = static_cast<int>(std::min<int64_t>(kBlock, end - b - kBlock));
        compute_corners<D>(x + (b + kBlock) * D, nb2, L, buf[cur ^ 1]);
        if (L.hashed) prefetch_rows<D, F, false>(table, nb2, buf[cur ^ 1]);
      }
      gather_level<D, F>(table, nb, buf[cur], y + b * n_out + l * F, n_out);
      cur ^= 1;
    }
  }
}

// d_params for the levels in `mine` (indices into lv), level after level (as forward_range),
// all points in ascending order.
template <int D, int F>
void backward_levels(const float* x, int64_t n, const LevelView* lv, const std::vector<int>& mine, const float* d_y,
                     int n_out, float* d_params) {
  if (mine.empty()) return;
  Corners<D> buf[2];
  const int m = static_cast<int>(mine.size());
  for (int t = 0; t < m; ++t) {
    const LevelView& L = lv[mine[t]];
    const int l = mine[t];
    compute_corners<D>(x, int(std::min<int64_t>(kBlock, n)), L, buf[0]);
    for (int64_t b = 0; b < n; b += kBlock) {
      const int nb = static_cast<int>(std::min<int64_t>(kBlock, n - b));
      const int cur = int((b / kBlock) & 1);
      if (b + kBlock < n) {
        const int nb2 = static_cast<int>(std::min<int64_t>(kBlock, n - b - kBlock));
        compute_corners<D>(x + (b + kBlock) * D, nb2, L, buf[cur ^ 1]);
        if (L.hashed) prefetch_rows<D, F, true>(d_params + L.offset, nb2, buf[cur ^ 1]);
      }
      scatter_level<D, F>(d_params + L.offset, nb, buf[cur], d_y + b * n_out + l * F, n_out);
    }
  }
}

// d_x[i, j] = sum_l N_l sum_k (dw_k / df_j) <table row k, dL/dy_l>; points [begin, end).
template <int D, int F>
void input_gradient_range(const float* x, int64_t begin, int64_t end, const float* params, const LevelView* lv,
                          int n_lv, const float* d_y, int n_out, float* d_x) {
  Corners<D> c;
  for (int64_t b = begin; b < end; b += kBlock) {
    const int nb = static_cast<int>(std::min<int64_t>(kBlock, end - b));
    const float* xb = x + b * D;
    float acc[kBlock][D] = {};
    for (int l = 0; l < n_lv; ++l) {
      compute_corners<D>(xb, nb, lv[l], c);
      const float* table = params + lv[l].offset;
      for (int i = 0; i < nb; ++i) {
        const float* g = d_y + (b + i) * n_out + l * F;
        float dot[1 << D];
        for (int k = 0; k < (1 << D); ++k) {
          const float* row = table + size_t(c.idx[k][i]) * F;
          float s = 0;
          for (int f = 0; f < F; ++f) s += row[f] * g[f];
          dot[k] = s;
        }
        for (int j = 0; j < D; ++j) {
          float s = 0;
          for (int k = 0; k < (1 << D); ++k) {
            float w = (k >> j) & 1 ? 1.0f : -1.0f;  // d/df_j of the factor along axis j
            for (int e = 0; e < D; ++e)
              if (e != j) w *= (k >> e) & 1 ? c.frac[e][i] : 1.0f - c.frac[e][i];
            s += w * dot[k];
          }
          acc[i][j] += lv[l].scale * s;
        }
      }
    }
    for (int i = 0; i < nb; ++i)
      for (int j = 0; j < D; ++j) {
        const float v = xb[i * D + j];
        d_x[(b + i) * D + j] = (v >= 0.0f && v <= 1.0f) ? acc[i][j] : 0.0f;
      }
  }
}

template <template <int, int> class Fn, typename... Args>
void dispatch(int d, int f, Args&&... args) {
  if (d == 2) {
    switch (f) {
      case 1:
        return Fn<2, 1>::run(args...);
      case 2:
        return Fn<2, 2>::run(args...);
      case 4:
        return Fn<2, 4>::run(args...);
      default:
        return Fn<2, 8>::run(args...);
    }
  }
  switch (f) {
    case 1:
      return Fn<3, 1>::run(args...);
    case 2:
      return Fn<3, 2>::run(args...);
    case 4:
      return Fn<3, 4>::run(args...);
    default:
      return Fn<3, 8>::run(args...);
  }
}

template <int D, int F>
struct ForwardFn {
  template <typename... A>
  static void run(A... a) {
    forward_range<D, F>(a...);
  }
};
template <int D, int F>
struct BackwardFn {
  template <typename... A>
  static void run(A... a) {
    backward_levels<D, F>(a...);
  }
};
template <int D, int F>
struct InputGradFn {
  template <typename... A>
  static void run(A... a) {
    input_gradient_range<D, F>(a...);
  }
};

std::vector<LevelView> level_views(const std::vector<HashGridLevel>& levels, int d) {
  std::vector<LevelView> out(levels.size());
  for (size_t l = 0; l < levels.size(); ++l) {
    const HashGridLevel& L = levels[l];
    LevelView& v = out[l];
    v.scale = static_cast<float>(L.resolution);
    v.max_cell = L.resolution - 1;
    v.hashed = L.hashed;
    v.offset = L.param_offset;
    v.mask = static_cast<uint32_t>(L.n_entries - 1);
    const uint32_t r = static_cast<uint32_t>(L.resolution + 1);
    for (int j = 0; j < 3; ++j) v.stride[j] = L.hashed ? kPrimes[j] : (j == 0 ? 1u : j == 1 ? r : r * r);
  }
  return out;
}

}  // namespace

HashGridEncoding::HashGridEncoding(const nlohmann::json& config) {
  ConfigReader r(config, "hash_grid");
  r.reject_unknown({"n_dims_in", "n_levels", "n_features_per_level", "log2_hashmap_size", "base_resolution",
                    "finest_resolution", "per_level_scale"});
  m_n_dims = static_cast<int>(r.get_int("n_dims_in", 3, 2, 3));
  m_n_levels = static_cast<int>(r.get_int("n_levels", 16, 1, 32));
  m_n_features = static_cast<int>(r.get_int("n_features_per_level", 2, 1, 8));
  if (m_n_features != 1 && m_n_features != 2 && m_n_features != 4 && m_n_features != 8)
    r.fail("n_features_per_level", "expected 1, 2, 4 or 8, got " + std::to_string(m_n_features));
  m_log2_size = static_cast<int>(r.get_int("log2_hashmap_size", 19, 4, 26));
  m_base_resolution = static_cast<int>(r.get_int("base_resolution", 16, 1, kMaxResolution));
  if (r.has("finest_resolution") && r.has("per_level_scale"))
    r.fail("per_level_scale", "give either finest_resolution or per_level_scale, not both");
  m_scale_given = r.has("per_level_scale");
  if (m_scale_given) {
    m_per_level_scale = r.get_double("per_level_scale", 2.0, 1.0, 16.0);
    m_finest_resolution = m_base_resolution * std::pow(m_per_level_scale, m_n_levels - 1);
    if (m_finest_resolution > kMaxResolution)
      r.fail("per_level_scale", "finest level would have resolution " + std::to_string(m_finest_resolution) + " > " +
                                    std::to_string(kMaxResolution));
  } else {
    m_finest_resolution = r.get_double("finest_resolution", 2048, m_base_resolution, kMaxResolution);
    m_per_level_scale =
        m_n_levels > 1 ? std::exp(std::log(m_finest_resolution / m_base_resolution) / (m_n_levels - 1)) : 1.0;
  }

  const uint64_t max_rows = uint64_t(1) << m_log2_size;
  size_t offset = 0;
  for (int l = 0; l < m_n_levels; ++l) {
    HashGridLevel lv;
    const double res = l == m_n_levels - 1 && !m_scale_given ? m_finest_resolution
                                                             : m_base_resolution * std::pow(m_per_level_scale, l);
    lv.resolution = std::max(1, static_cast<int>(std::lround(res)));
    uint64_t dense = 1;
    for (int j = 0; j < m_n_dims; ++j) dense *= uint64_t(lv.resolution) + 1;
    lv.hashed = dense > max_rows;
    lv.n_entries = lv.hashed ? max_rows : (dense + 7) / 8 * 8;
    lv.param_offset = offset;
    offset += lv.n_entries * m_n_features;
    m_levels.push_back(lv);
  }
  m_n_params = offset;
}

nlohmann::json HashGridEncoding::config() const {
  nlohmann::json c = {{"type", "hash_grid"},
                      {"n_dims_in", m_n_dims},
                      {"n_levels", m_n_levels},
                      {"n_features_per_level", m_n_features},
                      {"log2_hashmap_size", m_log2_size},
                      {"base_resolution", m_base_resolution}};
  if (m_scale_given)
    c["per_level_scale"] = m_per_level_scale;
  else
    c["finest_resolution"] = m_finest_resolution;
  return c;
}

double HashGridEncoding::flops_per_point_forward() const {
  const int corners = 1 << m_n_dims;
  // position/frac (~4 per dim), weights (d per corner), interpolation (2 F per corner)
  return double(m_n_levels) * (4.0 * m_n_dims + corners * (m_n_dims + 2.0 * m_n_features));
}

std::vector<ParamGroup> HashGridEncoding::param_groups() const {
  // One step counter a row: a point's backward writes all F features of each corner it touches.
  return {ParamGroup{0, m_n_params, /*weight_decay=*/false, /*sparse=*/true, "hash_table", m_n_features}};
}

void HashGridEncoding::init_params(float* params, uint64_t seed) const {
  const uint64_t s = splitmix64(seed ^ 0x6861736867726964ull);
  for (size_t i = 0; i < m_n_params; ++i) {
    const double u = unit_double(splitmix64(s + i));  // [0, 1)
    params[i] = static_cast<float>((2.0 * u - 1.0) * 1e-4);
  }
}

uint32_t HashGridEncoding::vertex_index(int level, const int* coords) const {
  const HashGridLevel& lv = m_levels[level];
  if (lv.hashed) {
    uint32_t h = 0;
    for (int j = 0; j < m_n_dims; ++j) h ^= static_cast<uint32_t>(coords[j]) * kPrimes[j];
    return h & static_cast<uint32_t>(lv.n_entries - 1);
  }
  uint32_t id = 0, stride = 1;
  for (int j = 0; j < m_n_dims; ++j) {
    id += static_cast<uint32_t>(coords[j]) * stride;
    stride *= static_cast<uint32_t>(lv.resolution + 1);
  }
  return id;
}

std::unique_ptr<ModuleContext> HashGridEncoding::forward(const float* x, int64_t n, const float* params, float* y,
                                                         bool need_context) const {
  const std::vector<LevelView> lv = level_views(m_levels, m_n_dims);
  const int n_out = n_outputs();
  ThreadPool::global().parallel_for(
      n,
      [&](int64_t begin, int64_t end, int) {
        dispatch<ForwardFn>(m_n_dims, m_n_features, x, begin, end, params, lv.data(), m_n_levels, y, n_out);
      },
      kBlock);
  return need_context ? std::make_unique<ModuleContext>() : nullptr;
}

void HashGridEncoding::backward(const ModuleContext*, const float* x, int64_t n, const float* params, const float* d_y,
                                float* d_params, float* d_x) const {
  const std::vector<LevelView> lv = level_views(m_levels, m_n_dims);
  const int n_out = n_outputs();
  ThreadPool& pool = ThreadPool::global();
  if (d_params && n > 0) {
    const int t = pool.size();
    pool.run_on_all([&](int thread) {
      std::vector<int> mine;
      for (int l = thread; l < m_n_levels; l += t) mine.push_back(l);
      dispatch<BackwardFn>(m_n_dims, m_n_features, x, n, lv.data(), mine, d_y, n_out, d_params);
    });
  }
  if (d_x) {
    pool.parallel_for(
        n,
        [&](int64_t begin, int64_t end, int) {
          dispatch<InputGradFn>(m_n_dims, m_n_features, x, begin, end, params, lv.data(), m_n_levels, d_y, n_out, d_x);
        },
        kBlock);
  }
}

void HashGridEncoding::forward_reference(const double* x, int64_t n, const double* params, double* y) const {
  const int d = m_n_dims, F = m_n_features, n_out = n_outputs();
  for (int64_t i = 0; i < n; ++i) {
    for (int l = 0; l < m_n_levels; ++l) {
      const HashGridLevel& lv = m_levels[l];
      int cell[3];
      double frac[3];
      for (int j = 0; j < d; ++j) {
        double v = x[i * d + j];
        v = v > 0 ? (v < 1 ? v : 1) : 0;
        const double p = v * lv.resolution;
        cell[j] = std::min(static_cast<int>(std::floor(p)), lv.resolution - 1);
        frac[j] = p - cell[j];
      }
      double* out = y + i * n_out + l * F;
      for (int f = 0; f < F; ++f) out[f] = 0;
      for (int k = 0; k < (1 << d); ++k) {
        int c[3];
        double w = 1;
        for (int j = 0; j < d; ++j) {
          const bool up = (k >> j) & 1;
          c[j] = cell[j] + (up ? 1 : 0);
          w *= up ? frac[j] : 1 - frac[j];
        }
        const double* row = params + lv.param_offset + size_t(vertex_index(l, c)) * F;
        for (int f = 0; f < F; ++f) out[f] += w * row[f];
      }
    }
  }
}

}  // namespace pleno
