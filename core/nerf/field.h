#pragma once
// A radiance field: (position, view direction) -> (density sigma, colour rgb), built from
// Modules and trained end to end. Positions are in the field's normalised box [0, 1]^3 (the
// trainer maps the dataset's aabb onto it); directions are unit vectors in world space. Sigma
// is per world unit (the trainer's t is in world units).
#include <cstdint>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/nn/module.h"

namespace pleno {

struct FieldContext {
  virtual ~FieldContext() = default;
};

// Per-sample conditioning: field inputs other than position and direction that travel with each
// training ray and so with every sample of it. Today the index of the training image the ray
// was drawn from (the per-image appearance embedding, nerfacto's, so exposure and white-balance
// changes between photos are not baked into the field); a capture time for dynamic scenes can
// join it. Every member is optional: null means "not given" and the field uses its neutral
// value (the mean appearance embedding), which is what novel views, renders and evaluation get.
struct SampleConditioning {
  const int32_t* image = nullptr;  // [n] training-image index of each sample, in [0, FieldConditioning::n_images)
};

// The conditioning a field's config asks for: what the trainer must give it per sample.
struct FieldConditioning {
  int n_images = 0;        // > 0: one learned appearance embedding per training image
  int appearance_dim = 0;  // its width (0 = no embedding)
  bool uses_image() const { return n_images > 0 && appearance_dim > 0; }
};

// Per-ray conditioning repeated over each ray's samples, for Field::forward_encoded.
class ConditioningBuffer {
 public:
  // per_ray: rays [0, n_rays); offsets [n_rays + 1] their samples' ranges (offsets[0] need not
  // be 0: samples are counted from it). The view stays valid until the next expand().
  SampleConditioning expand(const SampleConditioning& per_ray, const int64_t* offsets, int64_t n_rays);

 private:
  std::vector<int32_t> m_image;
};

// How a model places the samples of a ray for this field (read from the field's config).
struct FieldSampling {
  // n_coarse == 0: march the occupancy grid with a fixed step (ngp).
  // n_coarse > 0: hierarchical sampling (NeRF): n_coarse stratified samples over the ray's
  // interval in the scene box, evaluated by a second, coarse copy of the network; then n_fine
  // samples drawn by inverse CDF from the coarse weights, merged with the coarse boundaries and
  // evaluated by the (fine) network. No occupancy grid.
  int n_coarse = 0, n_fine = 0;
  float pdf_epsilon = 0;  // added to every coarse weight before the inverse CDF (NeRF: 1e-5)

  bool hierarchical() const { return n_coarse > 0; }
  int evaluations_per_ray() const { return hierarchical() ? 2 * n_coarse + n_fine : 0; }  // coarse + fine nets
};

class Field {
 public:
  virtual ~Field() = default;
  virtual nlohmann::json config() const = 0;  // full config, defaults filled in
  virtual size_t n_params() const = 0;
  virtual std::vector<ParamGroup> param_groups() const = 0;
  virtual void init_params(float* params, uint64_t seed) const = 0;
  // Whether colour depends on the direction (false when the config turns it off).
  virtual bool view_dependent() const = 0;
  virtual FieldSampling sampling() const { return {}; }
  // The per-sample conditioning the field takes (none by default).
  virtual FieldConditioning conditioning() const { return {}; }

  // pos [n, 3] in [0, 1]^3, dir [n, 3] unit; writes sigma [n] (>= 0, finite) and rgb [n, 3].
  virtual std::unique_ptr<FieldContext> forward(const float* pos, const float* dir, int64_t n, const float* params,
                                                float* sigma, float* rgb, bool need_context) const = 0;
  // ADDS dL/dparams given dL/dsigma [n] and dL/drgb [n, 3].
  virtual void backward(const FieldContext* ctx, const float* pos, const float* dir, int64_t n, const float* params,
                        const float* d_sigma, const float* d_rgb, float* d_params) const = 0;
  // Density only (occupancy-grid updates, density slices, meshing): pos [n, 3] -> sigma [n].
  virtual void density(const float* pos, int64_t n, const float* params, float* sigma) const = 0;

  // The position encoding a density pass computes and a later forward of the same points and
  // parameters can reuse instead of computing it again (ngp: the hash-grid features; the
  // trainer's compaction pass evaluates densities first and trains the samples it keeps).
  // Its width per point; 0 when the field has none to share.
  virtual int encoding_width() const { return 0; }
  // density(), also writing the encoding [n, encoding_width()] when encoding_width() > 0.
  virtual void density_encoded(const float* pos, int64_t n, const float* params, float* sigma,
                               float* encoding) const {
    (void)encoding;
    density(pos, n, params, sigma);
  }
  // The general forward, and the one training uses: forward() given the encoding
  // density_encoded() wrote for these points and parameters (null: computed here), point i's in
  // row rows[i] of `encoding` (row i when rows is null), and the samples' conditioning (null, or
  // null members: neutral values, as forward()). With neither it is forward(pos, ...); the
  // context it returns remembers the conditioning for backward().
  virtual std::unique_ptr<FieldContext> forward_encoded(const float* encoding, const int64_t* rows, const float* pos,
                                                        const float* dir, const SampleConditioning* cond, int64_t n,
                                                        const float* params, float* sigma, float* rgb,
                                                        bool need_context) const {
    (void)encoding;
    (void)rows;
    (void)cond;
    return forward(pos, dir, n, params, sigma, rgb, need_context);
  }
  // Plain double-precision forward from the modules' references: what the fp32 forward and
  // the finite-difference gradient check (tests/core/nerf/test_gradients.cpp) are measured
  // against. cond as forward_encoded's (null: neutral values).
  virtual void forward_reference(const double* pos, const double* dir, const SampleConditioning* cond, int64_t n,
                                 const double* params, double* sigma, double* rgb) const = 0;
};

// {"type": "ngp" | "nerf", ...}: ngp is the hash grid + SH + two small MLPs (instant-ngp's
// recipe, core/nerf/ngp_field.cpp); nerf the original positional-encoding MLP (core/nerf/nerf_field.cpp).
// Throws pleno::Error naming the field on bad config.
std::unique_ptr<Field> make_field(const nlohmann::json& config);
// The default config of a model name (one of field_models()).
nlohmann::json default_field_config(const std::string& model);
// The model names make_field/default_field_config know, for the CLI and the viewer.
std::vector<std::string> field_models();
// Small configurations of every field type for the gradient check.
std::vector<nlohmann::json> registered_field_configs();

// The field files' factories and defaults; the registry (core/nerf/field.cpp) dispatches to them.
std::unique_ptr<Field> make_ngp_field(const nlohmann::json& config);
nlohmann::json ngp_default_config();
std::unique_ptr<Field> make_nerf_field(const nlohmann::json& config);
nlohmann::json nerf_default_config();

}  // namespace pleno
