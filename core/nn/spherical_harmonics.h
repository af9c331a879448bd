#pragma once
// Real spherical harmonics of a direction, as used for the view-direction input of the colour
// MLP. degree = number of bands (tiny-cuda-nn convention): degree D gives D^2 outputs, bands
// l = 0..D-1, output index l^2 + l + m for m = -l..l. Sign convention: Condon-Shortley phase
// (Y_1^{-1} = -0.4886 y, Y_1^0 = 0.4886 z, Y_1^1 = -0.4886 x), identical to tiny-cuda-nn.
//
// Input convention: a unit direction (x, y, z) in [-1, 1]^3 taken as is (no 2x-1 remap as in
// tiny-cuda-nn and no normalisation: the caller passes unit vectors; the outputs are the
// polynomials below evaluated at the given point). d_x is the gradient of those polynomials.
//
// Config: {"type": "spherical_harmonics", "n_dims_in": 3, "degree": 4}. No parameters.
#include "core/nn/module.h"

namespace pleno {

class SphericalHarmonicsEncoding final : public Module {
 public:
  explicit SphericalHarmonicsEncoding(const nlohmann::json& config);

  int n_inputs() const override { return 3; }
  int n_outputs() const override { return m_degree * m_degree; }
  size_t n_params() const override { return 0; }
  nlohmann::json config() const override;
  void init_params(float*, uint64_t) const override {}
  double flops_per_point_forward() const override { return 3.0 * m_degree * m_degree; }

  std::unique_ptr<ModuleContext> forward(const float* x, int64_t n, const float* params, float* y,
                                         bool need_context) const override;
  void backward(const ModuleContext* ctx, const float* x, int64_t n, const float* params, const float* d_y,
                float* d_params, float* d_x) const override;
  void forward_reference(const double* x, int64_t n, const double* params, double* y) const override;
  // Uniform on the unit sphere (normalised Gaussian samples).
  void random_inputs(double* x, int64_t n, uint64_t seed) const override;
  std::vector<ParamGroup> param_groups() const override { return {}; }

  int degree() const { return m_degree; }

 private:
  int m_degree = 4;
};

}  // namespace pleno
