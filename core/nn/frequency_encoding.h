#pragma once
// Frequency (positional) encoding: each input coordinate x_j becomes sin/cos(pi * 2^k * x_j),
// k = 0 .. n_frequencies-1, optionally preceded by the raw inputs.
//
// Config: {"type": "frequency", "n_dims_in": 3, "n_frequencies": 6, "include_input": true}
// Output layout of one point (n_outputs = include_input * d + 2 * d * L):
//   [x_0 .. x_{d-1}]                      (only when include_input)
//   then for j = 0..d-1, for k = 0..L-1:  sin(pi 2^k x_j), cos(pi 2^k x_j)
// i.e. output (include_input ? d : 0) + 2 (j L + k) + {0: sin, 1: cos}.
// Inputs may be any finite real (typically [0, 1] or [-1, 1]); no parameters.
#include "core/nn/module.h"

namespace pleno {

class FrequencyEncoding final : public Module {
 public:
  explicit FrequencyEncoding(const nlohmann::json& config);

  int n_inputs() const override { return m_n_dims; }
  int n_outputs() const override { return m_n_outputs; }
  size_t n_params() const override { return 0; }
  nlohmann::json config() const override;
  void init_params(float*, uint64_t) const override {}
  double flops_per_point_forward() const override { return 30.0 * m_n_dims * m_n_frequencies; }

  std::unique_ptr<ModuleContext> forward(const float* x, int64_t n, const float* params, float* y,
                                         bool need_context) const override;
  // No parameters; writes d_x when given (d_params is untouched and may be null).
  void backward(const ModuleContext* ctx, const float* x, int64_t n, const float* params, const float* d_y,
                float* d_params, float* d_x) const override;
  void forward_reference(const double* x, int64_t n, const double* params, double* y) const override;
  std::vector<ParamGroup> param_groups() const override { return {}; }

  int n_frequencies() const { return m_n_frequencies; }
  bool include_input() const { return m_include_input; }

 private:
  int m_n_dims = 3;
  int m_n_frequencies = 6;
  bool m_include_input = true;
  int m_n_outputs = 0;
};

// sin(pi t) and cos(pi t) in fp32 for any finite t, accurate to a few ulp even for |t| >> 1:
// the period reduction t - 2 rint(t / 2) is exact in floating point, unlike rounding pi * t.
// Plain arithmetic so loops over it vectorise.
inline void sincospi(float t, float& s, float& c) {
  const float r = t - 2.0f * __builtin_rintf(0.5f * t);  // [-1, 1], exact
  const float q = __builtin_rintf(2.0f * r);             // quadrant, -2..2
  const float f = r - 0.5f * q;                          // [-1/4, 1/4], exact
  const float a = 3.14159265358979f * f, a2 = a * a;
  // Taylor series on |a| <= pi/4: truncation below 2e-9.
  const float sa = a * (1.0f + a2 * (-1.0f / 6 + a2 * (1.0f / 120 + a2 * (-1.0f / 5040 + a2 * (1.0f / 362880)))));
  const float ca =
      1.0f + a2 * (-0.5f + a2 * (1.0f / 24 + a2 * (-1.0f / 720 + a2 * (1.0f / 40320 - a2 * (1.0f / 3628800)))));
  const int qi = static_cast<int>(q) & 3;  // sin(pi f + q pi/2) rotates (sa, ca) by q quarter turns
  const float s0 = (qi & 1) ? ca : sa, c0 = (qi & 1) ? sa : ca;
  s = (qi & 2) ? -s0 : s0;
  c = (qi == 1 || qi == 2) ? -c0 : c0;
}

}  // namespace pleno
