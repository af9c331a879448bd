#include "core/nn/optimizer.h"

#include <immintrin.h>

#include <algorithm>
#include <cmath>

#include "core/util/error.h"
#include "core/util/log.h"
#include "core/util/thread_pool.h"

namespace pleno {

namespace {
constexpr int64_t kGrain = 1 << 13;  // entries per parallel work unit

double get_number(const nlohmann::json& j, const char* key, double def, const std::string& prefix) {
  if (!j.contains(key)) return def;
  if (!j[key].is_number()) throw Error(error_text("", prefix + key, "expected a number, got " + j[key].dump()));
  return j[key].get<double>();
}
}  // namespace

double LrSchedule::factor(int64_t step) const {
  const int64_t s = std::max<int64_t>(0, step - start);
  const int64_t iv = std::max<int64_t>(1, interval);
  switch (type) {
    case LrScheduleType::kConstant: return 1.0;
    case LrScheduleType::kStep: return std::pow(gamma, double(s / iv));
    case LrScheduleType::kExponential: return std::pow(gamma, double(s) / double(iv));
  }
  return 1.0;
}

AdamConfig adam_config_from_json(const nlohmann::json& j) {
  if (!j.is_object()) throw Error(error_text("", "optimizer", "expected an object"));
  AdamConfig c;
  c.lr = float(get_number(j, "lr", c.lr, "optimizer."));
  c.beta1 = float(get_number(j, "beta1", c.beta1, "optimizer."));
  c.beta2 = float(get_number(j, "beta2", c.beta2, "optimizer."));
  c.eps = float(get_number(j, "eps", c.eps, "optimizer."));
  c.weight_decay = float(get_number(j, "weight_decay", c.weight_decay, "optimizer."));
  if (!(c.lr >= 0)) throw Error(error_text("", "optimizer.lr", "expected a non-negative number"));
  if (!(c.beta1 >= 0 && c.beta1 < 1)) throw Error(error_text("", "optimizer.beta1", "expected a number in [0, 1)"));
  if (!(c.beta2 >= 0 && c.beta2 < 1)) throw Error(error_text("", "optimizer.beta2", "expected a number in [0, 1)"));
  if (!(c.eps > 0)) throw Error(error_text("", "optimizer.eps", "expected a positive number"));
  if (!(c.weight_decay >= 0)) throw Error(error_text("", "optimizer.weight_decay", "expected a non-negative number"));
  if (j.contains("schedule")) {
    const auto& s = j["schedule"];
    if (!s.is_object()) throw Error(error_text("", "optimizer.schedule", "expected an object"));
    const std::string type = s.value("type", std::string("constant"));
    if (type == "constant")
      c.schedule.type = LrScheduleType::kConstant;
    else if (type == "step")
      c.schedule.type = LrScheduleType::kStep;
    else if (type == "exponential")
      c.schedule.type = LrScheduleType::kExponential;
    else
      throw Error(error_text("", "optimizer.schedule.type", "expected constant, step or exponential, got \"" + type + "\""));
    c.schedule.interval = int64_t(get_number(s, "interval", double(c.schedule.interval), "optimizer.schedule."));
    c.schedule.gamma = get_number(s, "gamma", c.schedule.gamma, "optimizer.schedule.");
    c.schedule.start = int64_t(get_number(s, "start", double(c.schedule.start), "optimizer.schedule."));
    if (c.schedule.interval < 1)
      throw Error(error_text("", "optimizer.schedule.interval", "expected a positive integer"));
    if (!(c.schedule.gamma > 0)) throw Error(error_text("", "optimizer.schedule.gamma", "expected a positive number"));
  }
  return c;
}

nlohmann::json to_json(const AdamConfig& c) {
  const char* type = c.schedule.type == LrScheduleType::kConstant ? "constant"
                     : c.schedule.type == LrScheduleType::kStep   ? "step"
                                                                  : "exponential";
  return {{"lr", c.lr},
          {"beta1", c.beta1},
          {"beta2", c.beta2},
          {"eps", c.eps},
          {"weight_decay", c.weight_decay},
          {"schedule",
           {{"type", type}, {"interval", c.schedule.interval}, {"gamma", c.schedule.gamma}, {"start", c.schedule.start}}}};
}

Adam::Adam(size_t n_params, std::vector<ParamGroup> groups, const AdamConfig& config)
    : m_n(n_params), m_cfg(config), m_m(n_params, 0.0f), m_v(n_params, 0.0f) {
  std::sort(groups.begin(), groups.end(), [](const ParamGroup& a, const ParamGroup& b) { return a.offset < b.offset; });
  size_t pos = 0, sparse_rows = 0;
  for (const auto& g : groups) {
    if (g.size == 0) continue;
    if (g.offset < pos || g.offset + g.size > n_params)
      throw Error(error_text("", "param_groups", "group \"" + g.name + "\" overlaps another or lies outside the " +
                                                     std::to_string(n_params) + " parameters"));
    if (g.sparse && (g.row < 1 || g.size % size_t(g.row) != 0))
      throw Error(error_text("", "param_groups", "group \"" + g.name + "\" of " + std::to_string(g.size) +
                                                     " entries is not a whole number of rows of " +
                                                     std::to_string(g.row)));
    if (g.offset > pos) m_segments.push_back({pos, g.offset - pos, false, false, 0, 1});
    m_segments.push_back({g.offset, g.size, g.weight_decay, g.sparse, sparse_rows, g.sparse ? g.row : 1});
    if (g.sparse) {
      sparse_rows += g.size / size_t(g.row);
      m_sparse_entries += g.size;
    }
    pos = g.offset + g.size;
  }
  if (pos < n_params) m_segments.push_back({pos, n_params - pos, false, false, 0, 1});
  m_row_steps.assign(sparse_rows, 0);
}

double Adam::learning_rate() const { return double(m_cfg.lr) * m_cfg.schedule.factor(m_steps); }

void Adam::ensure_bias_tables(int64_t t) {
  if (m_bias_beta1 != m_cfg.beta1 || m_bias_beta2 != m_cfg.beta2) {
    m_bias1.clear();
    m_bias2.clear();
    m_bias_beta1 = m_cfg.beta1;
    m_bias_beta2 = m_cfg.beta2;
  }
  if (int64_t(m_bias1.size()) > t) return;
  const size_t want = std::max<size_t>(size_t(t) + 1, 2 * m_bias1.size());
  for (size_t k = m_bias1.size(); k < want; ++k) {
    // k = 0 never occurs in an update; 1 / (1 - beta^k) -> 1 as k grows.
    m_bias1.push_back(k == 0 ? 0.0f : float(1.0 / (1.0 - std::pow(double(m_cfg.beta1), double(k)))));
    m_bias2.push_back(k == 0 ? 0.0f : float(1.0 / (1.0 - std::pow(double(m_cfg.beta2), double(k)))));
  }
}

namespace {

// sqrt of a non-negative float (or NaN) without std::sqrt's errno branch and library call.
inline float sqrt_nonneg(float x) { return _mm_cvtss_f32(_mm_sqrt_ss(_mm_set_ss(x))); }

#if defined(__AVX512F__)
// 2^y for y <= 0 (-inf and underflow give 0): 2^n 2^f with n = round(y), |f| <= 1/2, and a
// degree-7 Taylor polynomial of 2^f (truncation error below 6e-9, under a float's rounding).
inline __m512 exp2_nonpos(__m512 y) {
  const __m512 n = _mm512_roundscale_ps(y, _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC);
  const __m512 f = _mm512_sub_ps(y, n);
  __m512 p = _mm512_set1_ps(1.5252734e-5f);  // ln2^7 / 7!
  p = _mm512_fmadd_ps(p, f, _mm512_set1_ps(1.5403530e-4f));
  p = _mm512_fmadd_ps(p, f, _mm512_set1_ps(1.3333558e-3f));
  p = _mm512_fmadd_ps(p, f, _mm512_set1_ps(9.6181291e-3f));
  p = _mm512_fmadd_ps(p, f, _mm512_set1_ps(5.5504109e-2f));
  p = _mm512_fmadd_ps(p, f, _mm512_set1_ps(2.4022651e-1f));
  p = _mm512_fmadd_ps(p, f, _mm512_set1_ps(6.9314718e-1f));
  p = _mm512_fmadd_ps(p, f, _mm512_set1_ps(1.0f));
  return _mm512_scalef_ps(p, n);
}

#endif

}  // namespace

bool Adam::step(float* params, const float* grads) { return update(params, grads, nullptr); }

bool Adam::step_and_clear(float* params, float* grads) { return update(params, grads, grads); }

bool Adam::update(float* params, const float* grads, float* clear) {
  ThreadPool& pool = ThreadPool::global();
  std::vector<char> bad(size_t(pool.size()), 0);
  pool.parallel_for(
      int64_t(m_n),
      [&](int64_t b, int64_t e, int t) {
        bool any = false;
        int64_t i = b;
#if defined(__AVX512DQ__)
        // One classification a vector (NaN or infinity), the scalar loop did not vectorise:
        // it took 14% of the update (bench_optimizer).
        __mmask16 nonfinite = 0;
        for (; i + 16 <= e; i += 16) nonfinite |= _mm512_fpclass_ps_mask(_mm512_loadu_ps(grads + i), 0x99);
        any = nonfinite != 0;
#endif
        for (; i < e; ++i) any |= !std::isfinite(grads[i]);
        bad[t] = any;
      },
      kGrain);
  if (std::any_of(bad.begin(), bad.end(), [](char c) { return c != 0; })) {
    ++m_skipped;
    if (clear)
      pool.parallel_for(int64_t(m_n), [&](int64_t b, int64_t e, int) { std::fill(clear + b, clear + e, 0.0f); }, kGrain);
    return false;
  }
  const int64_t t = m_steps + 1;
  ensure_bias_tables(t);
  // A row's own counter never exceeds the global step, so the tables cover it.
  const float lr = float(learning_rate());
  const float b1 = m_cfg.beta1, b2 = m_cfg.beta2, eps = m_cfg.eps, wd = m_cfg.weight_decay;
  const float c1 = m_bias1[t], c2 = m_bias2[t];
  float* m = m_m.data();
  float* v = m_v.data();
  pool.parallel_for(
      int64_t(m_n),
      [&](int64_t b, int64_t e, int) {
        for (const Segment& s : m_segments) {
          const int64_t first = int64_t(s.offset);
          const int64_t lo = std::max<int64_t>(b, first), hi = std::min<int64_t>(e, first + int64_t(s.size));
          if (lo >= hi) continue;
          const float decay = s.decay ? wd : 0.0f;
          if (!s.sparse) {
            for (int64_t i = lo; i < hi; ++i) {
              const float g = grads[i] + decay * params[i];
              m[i] = b1 * m[i] + (1.0f - b1) * g;
              v[i] = b2 * v[i] + (1.0f - b2) * g * g;
              params[i] -= lr * (m[i] * c1) / (std::sqrt(v[i] * c2) + eps);
            }
            if (clear) std::fill(clear + lo, clear + hi, 0.0f);
            continue;
          }
          // Whole rows, each in the chunk that holds its first entry (a row may end past hi).
          // Local restrict pointers: the stores below cannot alias the bias tables, and
          // sqrt_nonneg skips libm's errno path (v >= 0): 1.05-1.2x on bench_optimizer (under load).
          const int64_t row = s.row;
          uint32_t* __restrict steps = m_row_steps.data() + s.row_step_offset;  // [s.size / row]
          const float* __restrict bias1 = m_bias1.data();
          const float* __restrict bias2 = m_bias2.data();
          float* __restrict pp = params;
          float* __restrict mm = m;
          float* __restrict vv = v;
          int64_t r = (lo - first + row - 1) / row;
          const int64_t r_end = (hi - first + row - 1) / row;
#if defined(__AVX512F__) && defined(__BMI2__)
          if (16 % row == 0) {
            // 16 / row rows (16 entries) a vector, the counters and bias factors per row, masked
            // loads and stores: an untouched entry is neither changed nor cleared. Every lane
            // computes the same operations, so a row's update does not depend on which block
            // (and so which thread chunk) it falls in. The update is bound by its instructions,
            // not by memory (bfloat16 moments, half their bytes, measured the same), so the rows'
            // counters are one masked vector add, their bias factors are computed, and whole
            // blocks are stored unmasked: 10.7 -> 5.0 ms a step at lego_half's 25% of rows
            // touched (bench_optimizer, bench/RESULTS.md).
            const int per = int(16 / row);
            uint32_t starts = 0;  // the first lane of each row
            alignas(64) int32_t lane_row[16];
            for (int l = 0; l < 16; ++l) {
              lane_row[l] = l / int(row);
              if (l % int(row) == 0) starts |= 1u << l;
            }
            const __m512i vlane_row = _mm512_load_si512(lane_row);
            // A row's bias factors are exactly 1 in float once beta^t < 2^-26 for both betas
            // (1 - beta^t rounds to 1): rows past that count skip their computation (most rows
            // late in training), with the same result.
            const double log2_beta = std::log2(double(std::max(b1, b2)));
            const double mature_at = log2_beta < 0 ? std::ceil(26.0 / -log2_beta) : 0.0;
            const __m512i vmature = _mm512_set1_epi32(int32_t(std::min(mature_at, double(INT32_MAX))));
            const __m512 vb1 = _mm512_set1_ps(b1), vb1c = _mm512_set1_ps(1.0f - b1), vb2 = _mm512_set1_ps(b2),
                         vb2c = _mm512_set1_ps(1.0f - b2), vlr = _mm512_set1_ps(lr), veps = _mm512_set1_ps(eps),
                         vdecay = _mm512_set1_ps(decay), vone = _mm512_set1_ps(1.0f),
                         vlog2_b1 = _mm512_set1_ps(float(std::log2(double(b1)))),
                         vlog2_b2 = _mm512_set1_ps(float(std::log2(double(b2))));
            for (; r < r_end; r += per) {
              const int64_t i0 = first + r * row;
              const int rows_here = int(std::min<int64_t>(per, r_end - r));
              const __mmask16 in_range = __mmask16(rows_here == per ? 0xFFFFu : (1u << (row * rows_here)) - 1u);
              const __m512 g = _mm512_maskz_loadu_ps(in_range, grads + i0);
              const __mmask16 nz = _mm512_mask_cmp_ps_mask(in_range, g, _mm512_setzero_ps(), _CMP_NEQ_UQ);
              if (nz == 0) continue;
              // Bit k: row k has a gradient (rows are a power of two wide: OR each row's lanes
              // down into its first lane, then extract the first lanes' bits).
              uint32_t any = nz;
              for (int sh = 1; sh < int(row); sh <<= 1) any |= any >> sh;
              const __mmask16 touched = __mmask16(_pext_u32(any, starts));
              const __m512i cnt = _mm512_add_epi32(_mm512_maskz_loadu_epi32(touched, steps + r), _mm512_set1_epi32(1));
              _mm512_mask_storeu_epi32(steps + r, touched, cnt);
              // Each lane's bias factors 1 / (1 - beta^t) from its row's counter t, computed
              // rather than gathered from the tables: the two gathers were 40% of the update
              // (bench_optimizer). Within 1e-6 of the tables' values (exp2_nonpos's error over
              // 1 - beta^t, largest at t = 1).
              __m512 f1 = vone, f2 = vone;
              if (_mm512_mask_cmplt_epu32_mask(touched, cnt, vmature) != 0) {
                const __m512 t_lane = _mm512_cvtepu32_ps(_mm512_permutexvar_epi32(vlane_row, cnt));
                f1 = _mm512_maskz_div_ps(nz, vone, _mm512_sub_ps(vone, exp2_nonpos(_mm512_mul_ps(t_lane, vlog2_b1))));
                f2 = _mm512_maskz_div_ps(nz, vone, _mm512_sub_ps(vone, exp2_nonpos(_mm512_mul_ps(t_lane, vlog2_b2))));
              }
              // Whole vectors where the block lies inside the range (the usual case): masked
              // stores are slow on this machine, so untouched lanes write back what they read.
              const bool full = in_range == 0xFFFF;
              const __m512 p0 = full ? _mm512_loadu_ps(pp + i0) : _mm512_maskz_loadu_ps(nz, pp + i0);
              const __m512 m0 = full ? _mm512_loadu_ps(mm + i0) : _mm512_maskz_loadu_ps(nz, mm + i0);
              const __m512 v0 = full ? _mm512_loadu_ps(vv + i0) : _mm512_maskz_loadu_ps(nz, vv + i0);
              const __m512 gd = _mm512_fmadd_ps(vdecay, p0, g);
              const __m512 m1 = _mm512_fmadd_ps(vb1, m0, _mm512_mul_ps(vb1c, gd));
              const __m512 v1 = _mm512_fmadd_ps(vb2, v0, _mm512_mul_ps(_mm512_mul_ps(vb2c, gd), gd));
              const __m512 den = _mm512_add_ps(_mm512_sqrt_ps(_mm512_mul_ps(v1, f2)), veps);
              const __m512 p1 = _mm512_sub_ps(p0, _mm512_div_ps(_mm512_mul_ps(vlr, _mm512_mul_ps(m1, f1)), den));
              if (full) {
                _mm512_storeu_ps(mm + i0, _mm512_mask_blend_ps(nz, m0, m1));
                _mm512_storeu_ps(vv + i0, _mm512_mask_blend_ps(nz, v0, v1));
                _mm512_storeu_ps(pp + i0, _mm512_mask_blend_ps(nz, p0, p1));
              } else {
                _mm512_mask_storeu_ps(mm + i0, nz, m1);
                _mm512_mask_storeu_ps(vv + i0, nz, v1);
                _mm512_mask_storeu_ps(pp + i0, nz, p1);
              }
              if (clear) {
                if (full)
                  _mm512_storeu_ps(clear + i0, _mm512_setzero_ps());
                else
                  _mm512_mask_storeu_ps(clear + i0, nz, _mm512_setzero_ps());
              }
            }
          }
#endif
          for (; r < r_end; ++r) {
            const int64_t i0 = first + r * row;
            bool touched = false;
            for (int64_t i = i0; i < i0 + row; ++i) touched |= grads[i] != 0.0f;
            if (!touched) continue;  // untouched this step: nothing changes
            const uint32_t tr = ++steps[r];
            const float bc1 = bias1[tr], bc2 = bias2[tr];
            for (int64_t i = i0; i < i0 + row; ++i) {
              const float gi = grads[i];
              if (gi == 0.0f) continue;
              const float g = gi + decay * pp[i];
              const float mi = b1 * mm[i] + (1.0f - b1) * g;
              const float vi = b2 * vv[i] + (1.0f - b2) * g * g;
              mm[i] = mi;
              vv[i] = vi;
              pp[i] -= lr * (mi * bc1) / (sqrt_nonneg(vi * bc2) + eps);
              if (clear) clear[i] = 0.0f;
            }
          }
        }
      },
      kGrain);
  m_steps = t;
  return true;
}

void Adam::set_state(int64_t steps, int64_t skipped, std::vector<float> m, std::vector<float> v,
                     std::vector<uint32_t> row_steps) {
  if (row_steps.size() != m_row_steps.size() && row_steps.size() == m_sparse_entries) {
    // One counter an entry: each row keeps its entries' largest.
    std::vector<uint32_t> rows(m_row_steps.size(), 0);
    size_t entry = 0;
    for (const Segment& s : m_segments) {
      if (!s.sparse) continue;
      for (size_t r = 0; r < s.size / size_t(s.row); ++r)
        for (int k = 0; k < s.row; ++k, ++entry)
          rows[s.row_step_offset + r] = std::max(rows[s.row_step_offset + r], row_steps[entry]);
    }
    row_steps = std::move(rows);
  }
  if (m.size() != m_n || v.size() != m_n || row_steps.size() != m_row_steps.size() || steps < 0)
    throw Error(error_text("", "optimizer state", "sizes do not match the parameter layout"));
  for (uint32_t s : row_steps)
    if (int64_t(s) > steps) throw Error(error_text("", "optimizer state", "a row's step count exceeds the step count"));
  m_steps = steps;
  m_skipped = skipped;
  m_m = std::move(m);
  m_v = std::move(v);
  m_row_steps = std::move(row_steps);
}

}  // namespace pleno
