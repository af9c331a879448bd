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

#include "core/module.h"

namespace pleno {

struct FieldContext {
  virtual ~FieldContext() = default;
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

  // pos [n, 3] in [0, 1]^3, dir [n, 3] unit; writes sigma [n] (>= 0, finite) and rgb [n, 3].
  virtual std::unique_ptr<FieldContext> forward(const float* pos, const float* dir, int64_t n, const float* params,
                                                float* sigma, float* rgb, bool need_context) const = 0;
  // ADDS dL/dparams given dL/dsigma [n] and dL/drgb [n, 3].
  virtual void backward(const FieldContext* ctx, const float* pos, const float* dir, int64_t n, const float* params,
                        const float* d_sigma, const float* d_rgb, float* d_params) const = 0;
  // Density only (occupancy-grid updates, density slices, meshing): pos [n, 3] -> sigma [n].
  virtual void density(const float* pos, int64_t n, const float* params, float* sigma) const = 0;
};

// {"type": "ngp", ...} (hash grid + SH + two small MLPs, instant-ngp's recipe). Throws pleno::Error
// naming the field on bad config.
std::unique_ptr<Field> make_field(const nlohmann::json& config);
// The default config of a model name (one of field_models()).
nlohmann::json default_field_config(const std::string& model);
// The model names make_field/default_field_config know, for the CLI and the viewer.
std::vector<std::string> field_models();

}  // namespace pleno
