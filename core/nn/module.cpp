#include "core/nn/module.h"

#include <random>
#include <utility>

#include "core/util/error.h"

namespace pleno {

void Module::random_inputs(double* x, int64_t n, uint64_t seed) const {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (int64_t i = 0; i < n * n_inputs(); ++i) x[i] = u(rng);
}

std::unique_ptr<Module> make_module(const nlohmann::json& config) {
  if (!config.is_object() || !config.contains("type") || !config["type"].is_string())
    throw Error(error_text("", "type", "expected a module config object with a string \"type\""));
  if (auto m = make_encoding(config)) return m;
  if (auto m = make_mlp(config)) return m;
  throw Error(error_text("", "type", "unknown module type \"" + config["type"].get<std::string>() +
                                         "\"; expected frequency, hash_grid, spherical_harmonics or mlp"));
}

std::vector<nlohmann::json> registered_module_configs() {
  std::vector<nlohmann::json> all = encoding_registered_configs();
  for (auto& c : mlp_registered_configs()) all.push_back(c);
  return all;
}

void append_param_groups(std::vector<ParamGroup>* out, const std::vector<ParamGroup>& groups, size_t offset,
                         const std::string& prefix) {
  for (ParamGroup g : groups) {
    g.offset += offset;
    g.name = prefix + "." + g.name;
    out->push_back(std::move(g));
  }
}

}  // namespace pleno
