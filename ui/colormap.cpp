#include "ui/colormap.h"

#include <algorithm>
#include <cmath>

namespace pleno::ui {

namespace {
constexpr float kStops[6][3] = {{0.05f, 0.03f, 0.25f}, {0.10f, 0.35f, 0.85f}, {0.15f, 0.80f, 0.85f},
                                {0.95f, 0.90f, 0.25f}, {0.95f, 0.45f, 0.10f}, {0.55f, 0.05f, 0.05f}};
}

std::array<float, 3> ramp_color(float x) {
  if (!std::isfinite(x)) x = 0;
  const float s = std::clamp(x, 0.0f, 1.0f) * 5.0f;
  const int i = std::min(4, int(s));
  const float f = s - float(i);
  std::array<float, 3> c;
  for (int k = 0; k < 3; ++k) c[k] = kStops[i][k] + (kStops[i + 1][k] - kStops[i][k]) * f;
  return c;
}

std::vector<uint8_t> ramp_image(const std::vector<float>& values, float lo, float hi) {
  std::vector<uint8_t> out(values.size() * 4);
  const float inv = 1.0f / std::max(1e-12f, hi - lo);
  for (size_t i = 0; i < values.size(); ++i) {
    const auto c = ramp_color((values[i] - lo) * inv);
    for (int k = 0; k < 3; ++k) out[i * 4 + k] = uint8_t(std::lround(c[k] * 255.0f));
    out[i * 4 + 3] = 255;
  }
  return out;
}

}  // namespace pleno::ui
