#pragma once
// What a training run actually does, after defaults and the dataset have been taken into
// account: printed by `pleno train` / `pleno bench` and saved beside the snapshot, so a user can
// see what was used and what was left out because the scene does not need it (no distortion
// path for undistorted cameras, no cascades for a bounded object, no view dependence when
// turned off, no random background for opaque photos, ...).
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace pleno {

class Trainer;

struct ResolvedConfig {
  nlohmann::json json;              // machine-readable: every resolved choice
  std::vector<std::string> lines;   // human-readable, one choice per line ("used" and "left out")
};

ResolvedConfig resolve_training_config(const Trainer& trainer);

}  // namespace pleno
