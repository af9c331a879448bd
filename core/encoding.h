#pragma once
// The encodings: "frequency" (core/frequency_encoding.h), "hash_grid" (core/hash_grid.h) and
// "spherical_harmonics" (core/spherical_harmonics.h), all pleno::Module. make_encoding and
// encoding_registered_configs are declared in core/module.h.
#include <nlohmann/json.hpp>

#include "core/frequency_encoding.h"
#include "core/hash_grid.h"
#include "core/module.h"
#include "core/spherical_harmonics.h"

namespace pleno {

// The instant-ngp NeRF position encoding (DESIGN.md section 6): L=16, F=2, T=19, base 16,
// finest 2048. Used for training; too big for the finite-difference test, which uses the small
// registered configs instead.
nlohmann::json instant_ngp_hash_grid_config();

}  // namespace pleno
