#pragma once
// Fully fused multi-layer perceptron (the "mlp" Module), fp32, SIMD over the feature axis.
//
// Config (every key but "type" optional, defaults shown):
//   {"type": "mlp", "n_input_dims": 32, "n_output_dims": 16, "n_neurons": 64, "n_hidden_layers": 1,
//    "activation": "relu", "output_activation": "none" | "sigmoid" | "exp", "simd": "auto",
//    "precision": "fp32" | "bf16"}
//
// Shape: n_hidden_layers = D hidden layers of n_neurons, each followed by ReLU; D + 1 weight
// matrices in all. D = 0 is one linear map n_input_dims -> n_output_dims. Instant-ngp's density
// net 32->64->16 is D = 1, its colour net 32->64->64->3 is D = 2.
// No biases (as tiny-cuda-nn): callers that need an affine first layer append a constant-1
// input (the image fit does; tiny-cuda-nn pads encodings with ones for the same reason).
//
// Parameters: the D + 1 matrices back to back, layer l is W_l [out_l, in_l] row-major,
// y = act_out(W_D relu(... relu(W_0 x))). Init: Kaiming/He uniform U(+-sqrt(6 / fan_in)) for
// matrices followed by a ReLU, Xavier uniform U(+-sqrt(6 / (fan_in + fan_out))) for the output
// matrix; a fixed splitmix64 stream from the seed, so identical on every platform.
//
// Output activations: sigmoid; exp is trunc_exp: y = exp(min(z, 88)) (finite in fp32) and
// dy/dz = exp(clamp(z, -15, 15)), so huge or tiny densities neither overflow nor kill gradients.
//
// Fast path: point tiles of 96 rows, point-major activations, register-blocked FMA kernels
// (core/nn/mlp_kernels.h) for AVX-512, AVX2 or a portable fallback chosen at compile time (the
// build's -march); "simd" picks one of the compiled-in paths for tests ("auto" = the widest).
// Precision "bf16": the matrix products run as bf16 pair dot products with fp32 accumulation
// (vdpbf16ps, core/nn/mlp_bf16.h) - up to 2x the fp32 FMA rate, about 3 significant digits per
// product. It needs avx512_bf16 at run time; elsewhere it falls back to fp32 (logged once), so a
// config or snapshot that asks for bf16 runs on every machine. precision() is the resolved one.
// Threads: tiles split statically over ThreadPool::global(); weight gradients go to per-thread
// partial buffers summed in thread order, so results are bit-identical for a given thread count.
#include <string>
#include <vector>

#include "core/nn/module.h"

namespace pleno {

enum class OutputActivation { kNone, kSigmoid, kExp };
enum class SimdPath { kAuto, kAvx512, kAvx2, kScalar };
enum class Precision { kFp32, kBf16 };

struct MlpConfig {
  int n_input_dims = 32;
  int n_output_dims = 16;
  int n_neurons = 64;
  int n_hidden_layers = 1;
  OutputActivation output_activation = OutputActivation::kNone;
  SimdPath simd = SimdPath::kAuto;
  Precision precision = Precision::kFp32;
};

// Paths compiled into this binary, widest first (never contains kAuto).
std::vector<SimdPath> available_simd_paths();
const char* simd_path_name(SimdPath p);
const char* precision_name(Precision p);  // "fp32" | "bf16"
// "fp32" | "bf16"; throws pleno::Error naming `field` otherwise.
Precision precision_from_string(const std::string& s, const std::string& field = "mlp.precision");
// Whether precision bf16 runs as bf16 here (the CPU has avx512_bf16 and the build the kernels).
bool bf16_available();

class Mlp final : public Module {
 public:
  // Throws pleno::Error naming the field on a bad config.
  explicit Mlp(const nlohmann::json& config);
  explicit Mlp(const MlpConfig& config);

  int n_inputs() const override { return m_cfg.n_input_dims; }
  int n_outputs() const override { return m_cfg.n_output_dims; }
  size_t n_params() const override { return m_n_params; }
  nlohmann::json config() const override;
  void init_params(float* params, uint64_t seed) const override;
  double flops_per_point_forward() const override;
  // FLOPs of one point's backward (dW and dIn of every layer; the first layer's dIn only when
  // with_input_gradient).
  double flops_per_point_backward(bool with_input_gradient) const;

  std::unique_ptr<ModuleContext> forward(const float* x, int64_t n, const float* params, float* y,
                                         bool need_context) const override;
  void backward(const ModuleContext* ctx, const float* x, int64_t n, const float* params, const float* d_y,
                float* d_params, float* d_x) const override;
  void forward_reference(const double* x, int64_t n, const double* params, double* y) const override;
  void random_inputs(double* x, int64_t n, uint64_t seed) const override;
  std::vector<ParamGroup> param_groups() const override;

  const MlpConfig& mlp_config() const { return m_cfg; }
  SimdPath simd_path() const { return m_path; }  // the resolved path (never kAuto)
  Precision precision() const { return m_precision; }  // the resolved precision (bf16 only if available)
  int n_layers() const { return int(m_dims.size()) - 1; }  // weight matrices
  int layer_inputs(int l) const { return m_dims[l]; }
  int layer_outputs(int l) const { return m_dims[l + 1]; }
  size_t layer_offset(int l) const { return m_offsets[l]; }

 private:
  template <class S>
  std::unique_ptr<ModuleContext> forward_impl(const float* x, int64_t n, const float* params, float* y,
                                              bool need_context) const;
  template <class S>
  std::unique_ptr<ModuleContext> forward_bf16(const float* x, int64_t n, const float* params, float* y,
                                              bool need_context) const;
  template <class S>
  void backward_bf16(const ModuleContext* ctx, const float* x, int64_t n, const float* params, const float* d_y,
                     float* d_params, float* d_x) const;
  template <class S>
  void backward_impl(const ModuleContext* ctx, const float* x, int64_t n, const float* params, const float* d_y,
                     float* d_params, float* d_x) const;

  MlpConfig m_cfg;
  SimdPath m_path = SimdPath::kScalar;
  Precision m_precision = Precision::kFp32;
  std::vector<int> m_dims;        // [n_layers + 1]: input, hidden..., output widths
  std::vector<size_t> m_offsets;  // [n_layers]: start of W_l in the parameter vector
  size_t m_n_params = 0;
};

}  // namespace pleno
