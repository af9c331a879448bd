#include "core/nerf/appearance_choice.h"

#include "core/util/error.h"
#include "core/util/log.h"

namespace pleno {

AppearanceChoice choose_appearance(const Dataset& ds, int requested, bool field_takes_it) {
  if (requested < -1 || requested > 256)
    throw Error(error_text("", "appearance_embedding",
                           "expected -1 (auto), 0 (off) or a width in [1, 256], got " + std::to_string(requested)));
  AppearanceChoice c;
  c.requested = requested;
  const int n_train = int(ds.train.size());
  if (requested > 0) {
    if (!field_takes_it)
      throw Error(error_text("", "appearance_embedding", "this field has no appearance input (only ngp has one)"));
    c.dim = requested;
    c.reason = "asked";
  } else if (requested == 0) {
    c.reason = "asked";
  } else {
    int rgba = 0;
    for (const View& v : ds.train) rgba += v.channels() == 4;
    if (!field_takes_it) {
      c.reason = "auto: this field has no appearance input";
    } else if (rgba > 0) {
      c.reason = strprintf("auto: %d of %d training views have an alpha channel (synthetic renders share one "
                           "exposure: nothing for an embedding to explain)",
                           rgba, n_train);
    } else if (n_train < 2) {
      c.reason = "auto: one training image (its embedding would be the mean)";
    } else {
      c.reason = strprintf("auto: opaque photos, but on the fox it cost 1.9 dB on held-out views at 300 steps "
                           "(bench/RESULTS.md); ask for it with --appearance %d",
                           kMeasuredAppearanceDim);
    }
  }
  if (c.dim > 0) c.n_images = n_train;
  return c;
}

}  // namespace pleno
