// Placeholder until the MLPs land (issue 3): no MLPs registered yet.
#include "core/module.h"

namespace pleno {
std::unique_ptr<Module> make_mlp(const nlohmann::json&) { return nullptr; }
std::vector<nlohmann::json> mlp_registered_configs() { return {}; }
}  // namespace pleno
