#include "core/nn/spherical_harmonics.h"

#include <algorithm>
#include <cmath>
#include <random>

#include "core/nn/encoding_config.h"
#include "core/util/thread_pool.h"

namespace pleno {

namespace {

// Normalisation constants sqrt((2l+1)/(4 pi) (l-|m|)!/(l+|m|)!) (times sqrt 2 for m != 0)
// folded with the Legendre polynomial coefficients.
constexpr double kC0 = 0.28209479177387814;   // 1 / (2 sqrt(pi))
constexpr double kC1 = 0.48860251190291992;   // sqrt(3 / (4 pi))
constexpr double kC2a = 1.0925484305920792;   // sqrt(15 / (4 pi))
constexpr double kC2b = 0.31539156525252005;  // sqrt(5 / (16 pi))
constexpr double kC2c = 0.54627421529603959;  // sqrt(15 / (16 pi))
constexpr double kC3a = 0.59004358992664352;  // sqrt(35 / (32 pi))
constexpr double kC3b = 2.8906114426405538;   // sqrt(105 / (4 pi))
constexpr double kC3c = 0.45704579946446572;  // sqrt(21 / (32 pi))
constexpr double kC3d = 0.37317633259011540;  // sqrt(7 / (16 pi))
constexpr double kC3e = 1.4453057213202769;   // sqrt(105 / (16 pi))

// Y[0, degree^2) at (x, y, z). Shared by the fp32 path (T = float) and the reference (double).
template <typename T>
inline void sh_values(T x, T y, T z, int degree, T* out) {
  out[0] = T(kC0);
  if (degree <= 1) return;
  out[1] = -T(kC1) * y;
  out[2] = T(kC1) * z;
  out[3] = -T(kC1) * x;
  if (degree <= 2) return;
  const T xx = x * x, yy = y * y, zz = z * z;
  out[4] = T(kC2a) * x * y;
  out[5] = -T(kC2a) * y * z;
  out[6] = T(kC2b) * (T(3) * zz - T(1));
  out[7] = -T(kC2a) * x * z;
  out[8] = T(kC2c) * (xx - yy);
  if (degree <= 3) return;
  out[9] = -T(kC3a) * y * (T(3) * xx - yy);
  out[10] = T(kC3b) * x * y * z;
  out[11] = -T(kC3c) * y * (T(5) * zz - T(1));
  out[12] = T(kC3d) * z * (T(5) * zz - T(3));
  out[13] = -T(kC3c) * x * (T(5) * zz - T(1));
  out[14] = T(kC3e) * z * (xx - yy);
  out[15] = -T(kC3a) * x * (xx - T(3) * yy);
}

// (dL/dx, dL/dy, dL/dz) = sum_i g[i] grad Y_i(x, y, z).
inline void sh_input_gradient(float x, float y, float z, int degree, const float* g, float* d) {
  float dx = 0, dy = 0, dz = 0;
  if (degree > 1) {
    dy -= float(kC1) * g[1];
    dz += float(kC1) * g[2];
    dx -= float(kC1) * g[3];
  }
  if (degree > 2) {
    const float a = float(kC2a);
    dx += a * (y * g[4] - z * g[7]);
    dy += a * (x * g[4] - z * g[5]);
    dz -= a * (y * g[5] + x * g[7]);
    dz += float(6 * kC2b) * z * g[6];
    dx += float(2 * kC2c) * x * g[8];
    dy -= float(2 * kC2c) * y * g[8];
  }
  if (degree > 3) {
    const float xx = x * x, yy = y * y, zz = z * z;
    dx -= float(kC3a) * 6.0f * x * y * g[9];
    dy -= float(kC3a) * 3.0f * (xx - yy) * g[9];
    dx += float(kC3b) * y * z * g[10];
    dy += float(kC3b) * x * z * g[10];
    dz += float(kC3b) * x * y * g[10];
    dy -= float(kC3c) * (5.0f * zz - 1.0f) * g[11];
    dz -= float(kC3c) * 10.0f * y * z * g[11];
    dz += float(kC3d) * (15.0f * zz - 3.0f) * g[12];
    dx -= float(kC3c) * (5.0f * zz - 1.0f) * g[13];
    dz -= float(kC3c) * 10.0f * x * z * g[13];
    dx += float(2 * kC3e) * x * z * g[14];
    dy -= float(2 * kC3e) * y * z * g[14];
    dz += float(kC3e) * (xx - yy) * g[14];
    dx -= float(kC3a) * 3.0f * (xx - yy) * g[15];
    dy += float(kC3a) * 6.0f * x * y * g[15];
  }
  d[0] = dx;
  d[1] = dy;
  d[2] = dz;
}

}  // namespace

SphericalHarmonicsEncoding::SphericalHarmonicsEncoding(const nlohmann::json& config) {
  ConfigReader r(config, "spherical_harmonics");
  r.reject_unknown({"n_dims_in", "degree"});
  r.get_int("n_dims_in", 3, 3, 3);
  m_degree = static_cast<int>(r.get_int("degree", 4, 1, 4));
}

nlohmann::json SphericalHarmonicsEncoding::config() const {
  return {{"type", "spherical_harmonics"}, {"n_dims_in", 3}, {"degree", m_degree}};
}

std::unique_ptr<ModuleContext> SphericalHarmonicsEncoding::forward(const float* x, int64_t n, const float*, float* y,
                                                                   bool need_context) const {
  const int no = n_outputs(), deg = m_degree;
  ThreadPool::global().parallel_for(
      n,
      [&](int64_t begin, int64_t end, int) {
        for (int64_t i = begin; i < end; ++i) sh_values<float>(x[3 * i], x[3 * i + 1], x[3 * i + 2], deg, y + i * no);
      },
      256);
  return need_context ? std::make_unique<ModuleContext>() : nullptr;
}

void SphericalHarmonicsEncoding::backward(const ModuleContext*, const float* x, int64_t n, const float*,
                                          const float* d_y, float*, float* d_x) const {
  if (!d_x) return;
  const int no = n_outputs(), deg = m_degree;
  ThreadPool::global().parallel_for(
      n,
      [&](int64_t begin, int64_t end, int) {
        for (int64_t i = begin; i < end; ++i)
          sh_input_gradient(x[3 * i], x[3 * i + 1], x[3 * i + 2], deg, d_y + i * no, d_x + 3 * i);
      },
      256);
}

void SphericalHarmonicsEncoding::forward_reference(const double* x, int64_t n, const double*, double* y) const {
  for (int64_t i = 0; i < n; ++i)
    sh_values<double>(x[3 * i], x[3 * i + 1], x[3 * i + 2], m_degree, y + i * n_outputs());
}

void SphericalHarmonicsEncoding::random_inputs(double* x, int64_t n, uint64_t seed) const {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> g(0.0, 1.0);
  for (int64_t i = 0; i < n; ++i) {
    double v[3], len = 0;
    do {
      for (double& c : v) c = g(rng);
      len = std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    } while (len < 1e-6);
    for (int k = 0; k < 3; ++k) x[3 * i + k] = v[k] / len;
  }
}

}  // namespace pleno
