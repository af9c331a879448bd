#pragma once
// Multiresolution hash encoding (instant-ngp, Mueller et al. 2022) on the CPU.
//
// Config (defaults = the instant-ngp NeRF recipe):
//   {"type": "hash_grid", "n_dims_in": 3, "n_levels": 16, "n_features_per_level": 2,
//    "log2_hashmap_size": 19, "base_resolution": 16, "finest_resolution": 2048}
// or "per_level_scale": b instead of "finest_resolution" (not both).
//
// Level l has resolution N_l = round(base_resolution * b^l) cells per axis, b the per-level
// scale (from finest_resolution: b = (finest / base)^(1 / (L - 1))). An input x in [0, 1]^d
// (clamped; NaN -> 0) maps to x * N_l; vertices sit at integer positions 0..N_l, so x = k / N_l
// returns exactly the features of vertex k. A level whose (N_l + 1)^d vertices fit into 2^T
// rows is indexed densely (c_0 + c_1 (N+1) + c_2 (N+1)^2, no collisions); a larger level uses
// the spatial hash (c_0 * 1 ^ c_1 * 2654435761 ^ c_2 * 805459861) mod 2^T in uint32. Features
// are d-linearly interpolated (bilinear in 2D, trilinear in 3D) between the 2^d cell corners.
//
// Parameters: one fp32 table, level after level, each level [n_entries, F] row-major; level
// sizes are rounded up to 8 rows so a level starts on a 64-byte boundary for F = 2.
// Output of one point: [L, F], level-major (output l * F + f).
//
// Threads: forward and the d_x pass split points over ThreadPool::global(); the d_params
// scatter splits LEVELS (thread t owns levels l with l % n_threads == t, disjoint table
// ranges), so every table entry accumulates its points in ascending order: gradients are
// bit-identical for any thread count, without atomics.
#include <cstdint>
#include <vector>

#include "core/nn/module.h"

namespace pleno {

struct HashGridLevel {
  int resolution = 0;       // N: cells per axis; vertices 0..N per axis
  uint64_t n_entries = 0;   // table rows of this level (each n_features floats), multiple of 8
  size_t param_offset = 0;  // first float of this level in the parameter array
  bool hashed = false;      // spatial hash (true) or dense vertex index (false)
};

class HashGridEncoding final : public Module {
 public:
  explicit HashGridEncoding(const nlohmann::json& config);

  int n_inputs() const override { return m_n_dims; }
  int n_outputs() const override { return m_n_levels * m_n_features; }
  size_t n_params() const override { return m_n_params; }
  nlohmann::json config() const override;
  // Uniform in [-1e-4, 1e-4] (instant-ngp), from a counter-based hash of (seed, index).
  void init_params(float* params, uint64_t seed) const override;
  double flops_per_point_forward() const override;

  // The context is empty: backward recomputes corner indices and weights from x, which is far
  // cheaper than storing 2^d indices + weights per level and point.
  std::unique_ptr<ModuleContext> forward(const float* x, int64_t n, const float* params, float* y,
                                         bool need_context) const override;
  // ADDS into d_params (scatter-add over the 2^d corners of every level); WRITES d_x when not
  // null (a separate point-parallel pass; 0 for coordinates clamped from outside [0, 1]).
  void backward(const ModuleContext* ctx, const float* x, int64_t n, const float* params, const float* d_y,
                float* d_params, float* d_x) const override;
  void forward_reference(const double* x, int64_t n, const double* params, double* y) const override;
  // One group "hash_table": sparse (untouched rows get no Adam update), no weight decay.
  std::vector<ParamGroup> param_groups() const override;

  int n_dims() const { return m_n_dims; }
  int n_levels() const { return m_n_levels; }
  int n_features_per_level() const { return m_n_features; }
  int log2_hashmap_size() const { return m_log2_size; }
  int base_resolution() const { return m_base_resolution; }
  double per_level_scale() const { return m_per_level_scale; }
  const std::vector<HashGridLevel>& levels() const { return m_levels; }
  // Row of vertex `coords` [n_dims] (each in 0..N_l) within level `level` (add the level's
  // param_offset / F for the absolute row).
  uint32_t vertex_index(int level, const int* coords) const;

 private:
  int m_n_dims = 3;
  int m_n_levels = 16;
  int m_n_features = 2;
  int m_log2_size = 19;
  int m_base_resolution = 16;
  bool m_scale_given = false;  // config had per_level_scale (else finest_resolution)
  double m_finest_resolution = 2048;
  double m_per_level_scale = 1;
  std::vector<HashGridLevel> m_levels;
  size_t m_n_params = 0;
};

}  // namespace pleno
