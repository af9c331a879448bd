#pragma once
// The interface every trainable component implements (encodings, MLPs): a batched
// differentiable function y = f(x; theta) over n points.
//
// Layout: arrays are row-major and point-major: x is [n, n_inputs()], y is [n, n_outputs()].
// Parameters are one flat float array of n_params() owned by the caller.
// Threads: forward and backward split the batch over ThreadPool::global() themselves and are
// deterministic for a given thread count; never call them from inside a parallel_for body.
#include <cstdint>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace pleno {

// What a forward pass saved for its backward pass (activations, ...). No hidden caches: the
// module object itself is immutable after construction.
struct ModuleContext {
  virtual ~ModuleContext() = default;
};

// A contiguous range of parameters with its optimiser treatment.
struct ParamGroup {
  size_t offset = 0, size = 0;
  bool weight_decay = false;   // L2 decay applies (MLP weights only)
  bool sparse = false;         // entries with exactly zero gradient this step are skipped (hash tables)
  std::string name;
  // Sparse groups: entries per optimiser step counter (a hash table row's features, which a
  // step touches together); size is a multiple of it.
  int row = 1;
};

// Appends `groups` to `out` with their offsets shifted by `offset` and names prefixed "prefix." —
// how a model made of modules lays their parameters end to end.
void append_param_groups(std::vector<ParamGroup>* out, const std::vector<ParamGroup>& groups, size_t offset,
                         const std::string& prefix);

class Module {
 public:
  virtual ~Module() = default;
  virtual int n_inputs() const = 0;
  virtual int n_outputs() const = 0;
  virtual size_t n_params() const = 0;
  // The JSON this module was built from, with every default filled in (saved in snapshots).
  virtual nlohmann::json config() const = 0;
  // Deterministic initialisation of params[0, n_params()) from seed.
  virtual void init_params(float* params, uint64_t seed) const = 0;
  // FLOPs of one point's forward pass (for benchmarks), 0 if not meaningful.
  virtual double flops_per_point_forward() const { return 0; }

  // y = f(x). Returns the context for backward when need_context, else nullptr.
  virtual std::unique_ptr<ModuleContext> forward(const float* x, int64_t n, const float* params, float* y,
                                                 bool need_context) const = 0;
  // Given dL/dy, ADDS dL/dtheta into d_params [n_params()] and, when d_x is not null and
  // supports_input_gradient(), WRITES dL/dx [n, n_inputs()].
  virtual void backward(const ModuleContext* ctx, const float* x, int64_t n, const float* params, const float* d_y,
                        float* d_params, float* d_x) const = 0;
  virtual bool supports_input_gradient() const { return true; }

  // Plain scalar double-precision forward: the reference the fast path and the
  // finite-difference gradient check are measured against.
  virtual void forward_reference(const double* x, int64_t n, const double* params, double* y) const = 0;
  // Inputs from the module's domain for tests (default: uniform in [0, 1)).
  virtual void random_inputs(double* x, int64_t n, uint64_t seed) const;

  virtual std::vector<ParamGroup> param_groups() const { return {ParamGroup{0, n_params(), false, false, "params"}}; }
};

// Builds any registered module from its config: {"type": "frequency" | "hash_grid" |
// "spherical_harmonics" | "mlp", ...}. Throws pleno::Error naming the field on bad config.
std::unique_ptr<Module> make_module(const nlohmann::json& config);

// Every configuration the project trains with, for the gradient check test. Each component's
// source file contributes its own list.
std::vector<nlohmann::json> registered_module_configs();
std::vector<nlohmann::json> encoding_registered_configs();  // core/nn/encoding.cpp
std::vector<nlohmann::json> mlp_registered_configs();       // core/nn/mlp.cpp

// Factories of the component files; make_module dispatches to them.
std::unique_ptr<Module> make_encoding(const nlohmann::json& config);  // nullptr if type is not an encoding
std::unique_ptr<Module> make_mlp(const nlohmann::json& config);       // nullptr if type is not "mlp"

}  // namespace pleno
