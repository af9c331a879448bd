// Encoding factory and the configurations the gradient check runs over.
#include "core/nn/encoding.h"

namespace pleno {

std::unique_ptr<Module> make_encoding(const nlohmann::json& config) {
  if (!config.is_object() || !config.contains("type") || !config["type"].is_string()) return nullptr;
  const std::string type = config["type"].get<std::string>();
  if (type == "frequency") return std::make_unique<FrequencyEncoding>(config);
  if (type == "hash_grid") return std::make_unique<HashGridEncoding>(config);
  if (type == "spherical_harmonics") return std::make_unique<SphericalHarmonicsEncoding>(config);
  return nullptr;
}

nlohmann::json instant_ngp_hash_grid_config() {
  return {{"type", "hash_grid"},     {"n_dims_in", 3},        {"n_levels", 16},           {"n_features_per_level", 2},
          {"log2_hashmap_size", 19}, {"base_resolution", 16}, {"finest_resolution", 2048}};
}

// Small versions of every encoding the project trains with: each hash grid has both dense and
// hashed levels (2^T small enough that the finer levels overflow it), so both index paths and
// hash collisions are exercised by the finite-difference check.
std::vector<nlohmann::json> encoding_registered_configs() {
  std::vector<nlohmann::json> c;
  // Frequency: the image-fitting exercise (2D, L = 6), the NeRF position/direction style (3D).
  c.push_back({{"type", "frequency"}, {"n_dims_in", 2}, {"n_frequencies", 6}, {"include_input", true}});
  c.push_back({{"type", "frequency"}, {"n_dims_in", 2}, {"n_frequencies", 6}, {"include_input", false}});
  c.push_back({{"type", "frequency"}, {"n_dims_in", 3}, {"n_frequencies", 10}, {"include_input", true}});
  c.push_back({{"type", "frequency"}, {"n_dims_in", 3}, {"n_frequencies", 4}, {"include_input", false}});
  // Hash grid, 3D: base 4, finest 64: levels 4^3.. dense, 2^10 rows overflow from res 10 on.
  c.push_back({{"type", "hash_grid"},
               {"n_dims_in", 3},
               {"n_levels", 4},
               {"n_features_per_level", 2},
               {"log2_hashmap_size", 10},
               {"base_resolution", 4},
               {"finest_resolution", 64}});
  c.push_back({{"type", "hash_grid"},
               {"n_dims_in", 3},
               {"n_levels", 3},
               {"n_features_per_level", 1},
               {"log2_hashmap_size", 9},
               {"base_resolution", 3},
               {"per_level_scale", 2.0}});
  c.push_back({{"type", "hash_grid"},
               {"n_dims_in", 3},
               {"n_levels", 2},
               {"n_features_per_level", 4},
               {"log2_hashmap_size", 8},
               {"base_resolution", 4},
               {"finest_resolution", 16}});
  c.push_back({{"type", "hash_grid"},
               {"n_dims_in", 3},
               {"n_levels", 2},
               {"n_features_per_level", 8},
               {"log2_hashmap_size", 7},
               {"base_resolution", 2},
               {"finest_resolution", 8}});
  // Hash grid, 2D (image fitting): dense up to 31^2 < 2^10, hashed above.
  c.push_back({{"type", "hash_grid"},
               {"n_dims_in", 2},
               {"n_levels", 4},
               {"n_features_per_level", 2},
               {"log2_hashmap_size", 10},
               {"base_resolution", 8},
               {"finest_resolution", 128}});
  c.push_back({{"type", "hash_grid"},
               {"n_dims_in", 2},
               {"n_levels", 3},
               {"n_features_per_level", 4},
               {"log2_hashmap_size", 8},
               {"base_resolution", 4},
               {"finest_resolution", 64}});
  // Spherical harmonics of the view direction, every degree.
  for (int deg = 1; deg <= 4; ++deg) c.push_back({{"type", "spherical_harmonics"}, {"n_dims_in", 3}, {"degree", deg}});
  return c;
}

}  // namespace pleno
