#pragma once
// The viewer's colour ramp on the CPU (the same one shaders/image_frag.glsl uses): dark blue ->
// cyan -> yellow -> dark red, for heatmaps drawn as ImGui images.
#include <array>
#include <cstdint>
#include <vector>

namespace pleno::ui {

std::array<float, 3> ramp_color(float x);  // x clamped to [0, 1]
// values [n] -> RGBA8 [n * 4]; value v maps to ramp((v - lo) / (hi - lo)); alpha 255.
std::vector<uint8_t> ramp_image(const std::vector<float>& values, float lo, float hi);

}  // namespace pleno::ui
