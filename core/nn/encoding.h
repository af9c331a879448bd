#pragma once
// The encodings: "frequency" (core/nn/frequency_encoding.h), "hash_grid" (core/nn/hash_grid.h) and
// "spherical_harmonics" (core/nn/spherical_harmonics.h), all pleno::Module. make_encoding and
// encoding_registered_configs are declared in core/nn/module.h.
#include <nlohmann/json.hpp>

#include "core/nn/frequency_encoding.h"
#include "core/nn/hash_grid.h"
#include "core/nn/module.h"
#include "core/nn/spherical_harmonics.h"

namespace pleno {

// The instant-ngp NeRF position encoding (docs/ARCHITECTURE.md section 6): L=16, F=2, T=19, base 16,
// finest 2048. Used for training; too big for the finite-difference test, which uses the small
// registered configs instead.
nlohmann::json instant_ngp_hash_grid_config();

}  // namespace pleno
