// Placeholder until the encodings land (issue 3): no encodings registered yet.
#include "core/module.h"

namespace pleno {
std::unique_ptr<Module> make_encoding(const nlohmann::json&) { return nullptr; }
std::vector<nlohmann::json> encoding_registered_configs() { return {}; }
}  // namespace pleno
