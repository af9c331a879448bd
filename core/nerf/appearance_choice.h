#pragma once
// Whether a training run learns a per-image appearance embedding (nerfacto's: a small learned
// vector per training image fed to the colour network, so exposure and white-balance changes
// between the photos of a capture are explained by the image's vector instead of being baked
// into the field; novel views, renders and evaluation use the mean vector):
// TrainerOptions::appearance_embedding.
//
//   -1 (auto)  off, for now, with the reason: RGBA views (synthetic renders: one exposure for
//              all, nothing to explain); fields without the input (nerf); and opaque photos too,
//              because on the fox, the one real capture measured, it cost 1.9 dB on the
//              held-out views at 300 steps (20.95 against 22.84 dB, bench/RESULTS.md, issue 16):
//              held-out views render with the mean embedding, and early in training the
//              per-image vectors absorb what the field should learn. Longer runs and other
//              captures may turn it on for opaque photos (kMeasuredAppearanceDim is the width
//              measured).
//   0          off.
//   D > 0      on with D numbers per image (an error for fields without the input, nerf).
#include <nlohmann/json.hpp>
#include <string>

#include "core/data/dataset.h"

namespace pleno {

// The width measured on the fox (bench/RESULTS.md, issue 16): what to ask for with D > 0.
constexpr int kMeasuredAppearanceDim = 16;

struct AppearanceChoice {
  int requested = 0;   // as asked (-1 = auto)
  int dim = 0;         // the decision: numbers per training image, 0 = off
  int n_images = 0;    // rows of the table (the training views) when dim > 0
  std::string reason;  // one line: why
};

// field_takes_it: the field's config has an "appearance_embedding" entry. Throws pleno::Error
// naming "appearance_embedding" for a value below -1 or above 256, or D > 0 with a field
// without the input.
AppearanceChoice choose_appearance(const Dataset& dataset, int requested, bool field_takes_it);

}  // namespace pleno
