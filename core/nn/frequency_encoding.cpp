#include "core/nn/frequency_encoding.h"

#include <algorithm>
#include <cmath>

#include "core/nn/encoding_config.h"
#include "core/util/thread_pool.h"

namespace pleno {

namespace {
constexpr int kChunk = 32;       // points per inner block (sin/cos temporaries: 2 x 64 KiB at most)
constexpr int kMaxPhases = 512;  // n_dims * n_frequencies upper bound (16 * 32)
constexpr double kPi = 3.14159265358979323846;
}  // namespace

FrequencyEncoding::FrequencyEncoding(const nlohmann::json& config) {
  ConfigReader r(config, "frequency");
  r.reject_unknown({"n_dims_in", "n_frequencies", "include_input"});
  m_n_dims = static_cast<int>(r.get_int("n_dims_in", 3, 1, 16));
  m_n_frequencies = static_cast<int>(r.get_int("n_frequencies", 6, 0, 32));
  m_include_input = r.get_bool("include_input", true);
  m_n_outputs = (m_include_input ? m_n_dims : 0) + 2 * m_n_dims * m_n_frequencies;
  if (m_n_outputs == 0) r.fail("n_frequencies", "expected >= 1 when include_input is false, got 0");
}

nlohmann::json FrequencyEncoding::config() const {
  return {{"type", "frequency"},
          {"n_dims_in", m_n_dims},
          {"n_frequencies", m_n_frequencies},
          {"include_input", m_include_input}};
}

namespace {

// Phases t = 2^k x_j of `nb` points into t[i * P + j * L + k]; then sin/cos(pi t) in place.
// Multiplying by 2^k is exact, so the fp32 phase carries no rounding beyond x itself.
void chunk_sincos(const float* x, int nb, int d, int L, float* s, float* c) {
  const int P = d * L;
  float pow2[32];
  for (int k = 0; k < L; ++k) pow2[k] = std::ldexp(1.0f, k);
  for (int i = 0; i < nb; ++i)
    for (int j = 0; j < d; ++j) {
      const float xj = x[i * d + j];
      for (int k = 0; k < L; ++k) s[i * P + j * L + k] = xj * pow2[k];
    }
  const int m = nb * P;
#pragma GCC ivdep
  for (int e = 0; e < m; ++e) sincospi(s[e], s[e], c[e]);
}

}  // namespace

std::unique_ptr<ModuleContext> FrequencyEncoding::forward(const float* x, int64_t n, const float*, float* y,
                                                          bool need_context) const {
  const int d = m_n_dims, L = m_n_frequencies, no = m_n_outputs, P = d * L;
  const int skip = m_include_input ? d : 0;
  ThreadPool::global().parallel_for(
      n,
      [&](int64_t begin, int64_t end, int) {
        alignas(64) float s[kChunk * kMaxPhases], c[kChunk * kMaxPhases];
        for (int64_t b = begin; b < end; b += kChunk) {
          const int nb = static_cast<int>(std::min<int64_t>(kChunk, end - b));
          chunk_sincos(x + b * d, nb, d, L, s, c);
          for (int i = 0; i < nb; ++i) {
            float* yi = y + (b + i) * no;
            for (int j = 0; j < skip; ++j) yi[j] = x[(b + i) * d + j];
            for (int p = 0; p < P; ++p) {
              yi[skip + 2 * p] = s[i * P + p];
              yi[skip + 2 * p + 1] = c[i * P + p];
            }
          }
        }
      },
      kChunk);
  return need_context ? std::make_unique<ModuleContext>() : nullptr;
}

void FrequencyEncoding::backward(const ModuleContext*, const float* x, int64_t n, const float*, const float* d_y,
                                 float*, float* d_x) const {
  if (!d_x) return;
  const int d = m_n_dims, L = m_n_frequencies, no = m_n_outputs, P = d * L;
  const int skip = m_include_input ? d : 0;
  float pow2[32];
  for (int k = 0; k < L; ++k) pow2[k] = std::ldexp(1.0f, k);
  ThreadPool::global().parallel_for(
      n,
      [&](int64_t begin, int64_t end, int) {
        alignas(64) float s[kChunk * kMaxPhases], c[kChunk * kMaxPhases];
        for (int64_t b = begin; b < end; b += kChunk) {
          const int nb = static_cast<int>(std::min<int64_t>(kChunk, end - b));
          chunk_sincos(x + b * d, nb, d, L, s, c);
          for (int i = 0; i < nb; ++i) {
            const float* gi = d_y + (b + i) * no;
            for (int j = 0; j < d; ++j) {
              // d sin(pi 2^k x)/dx = pi 2^k cos(.), d cos(pi 2^k x)/dx = -pi 2^k sin(.)
              float acc = 0.0f;
              for (int k = 0; k < L; ++k) {
                const int p = j * L + k;
                acc += pow2[k] * (gi[skip + 2 * p] * c[i * P + p] - gi[skip + 2 * p + 1] * s[i * P + p]);
              }
              d_x[(b + i) * d + j] = static_cast<float>(kPi) * acc + (skip ? gi[j] : 0.0f);
            }
          }
        }
      },
      kChunk);
}

void FrequencyEncoding::forward_reference(const double* x, int64_t n, const double*, double* y) const {
  const int d = m_n_dims, L = m_n_frequencies, no = m_n_outputs;
  const int skip = m_include_input ? d : 0;
  for (int64_t i = 0; i < n; ++i) {
    for (int j = 0; j < skip; ++j) y[i * no + j] = x[i * d + j];
    for (int j = 0; j < d; ++j)
      for (int k = 0; k < L; ++k) {
        const double a = kPi * std::ldexp(1.0, k) * x[i * d + j];
        y[i * no + skip + 2 * (j * L + k)] = std::sin(a);
        y[i * no + skip + 2 * (j * L + k) + 1] = std::cos(a);
      }
  }
}

}  // namespace pleno
