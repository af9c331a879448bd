// The field registry: model names, their default configs and factories.
#include "core/nerf/field.h"

#include <algorithm>

#include "core/util/error.h"

namespace pleno {

std::vector<std::string> field_models() {
  return {"ngp", "nerf"};
}

nlohmann::json default_field_config(const std::string& model) {
  if (model == "ngp") return ngp_default_config();
  if (model == "nerf") return nerf_default_config();
  throw Error(error_text("", "model", "unknown model \"" + model + "\"; expected ngp or nerf"));
}

std::unique_ptr<Field> make_field(const nlohmann::json& config) {
  if (!config.is_object()) throw Error(error_text("", "model", "expected a field config object"));
  const std::string type = config.value("type", std::string("ngp"));
  if (type == "ngp") return make_ngp_field(config);
  if (type == "nerf") return make_nerf_field(config);
  throw Error(error_text("", "model.type", "unknown field type \"" + type + "\"; expected ngp or nerf"));
}

SampleConditioning ConditioningBuffer::expand(const SampleConditioning& per_ray, const int64_t* offsets,
                                             int64_t n_rays) {
  SampleConditioning out;
  if (per_ray.image) {
    const int64_t s0 = offsets[0];
    m_image.resize(size_t(offsets[n_rays] - s0));
    for (int64_t r = 0; r < n_rays; ++r)
      std::fill(m_image.begin() + (offsets[r] - s0), m_image.begin() + (offsets[r + 1] - s0), per_ray.image[r]);
    out.image = m_image.data();
  }
  return out;
}

std::vector<nlohmann::json> registered_field_configs() {
  auto small_nerf = [](int width, int layers, int skip, const char* act, bool bias, bool view) {
    return nlohmann::json{{"type", "nerf"},
                          {"position_encoding", {{"n_frequencies", 3}}},
                          {"direction_encoding", {{"n_frequencies", 2}}},
                          {"n_neurons", width},
                          {"n_layers", layers},
                          {"skip_layer", skip},
                          {"colour_neurons", width / 2},
                          {"density_activation", act},
                          {"bias", bias},
                          {"view_dependent", view}};
  };
  nlohmann::json ngp = ngp_default_config();
  ngp.merge_patch(
      {{"grid", {{"n_levels", 3}, {"log2_hashmap_size", 6}, {"base_resolution", 2}, {"finest_resolution", 16}}},
       {"density_mlp", {{"n_neurons", 8}, {"precision", "fp32"}}},  // checked against the fp64 reference
       {"direction_encoding", {{"degree", 2}}},
       {"colour_mlp", {{"n_neurons", 8}, {"precision", "fp32"}}}});
  // The per-image appearance embedding: 3 training images, 4 numbers each.
  nlohmann::json ngp_appearance = ngp;
  ngp_appearance["appearance_embedding"] = {{"dim", 4}, {"n_images", 3}};
  return {
      small_nerf(16, 4, 2, "relu", true, true),       // the default's shape (skip mid-trunk), narrow
      small_nerf(12, 3, 0, "softplus", false, true),  // skip after the first layer, no bias input
      small_nerf(8, 3, 1, "trunc_exp", true, false),  // skip before the last layer, no view branch
      ngp,
      ngp_appearance,
  };
}

}  // namespace pleno
