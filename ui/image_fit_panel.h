#pragma once
// The image-fitting window: the 2D coordinate-MLP exercise live (target, reconstruction, PSNR
// against training time, positional encoding on/off). A plain function over explicit state.
#include <imgui.h>

#include <optional>
#include <string>

#include "core/study/image_fit.h"
#include "ui/image_fit_runner.h"

namespace pleno::ui {

struct ImageFitPanelState {
  bool open = false;
  std::string image_path;  // empty: the first training view of the loaded dataset
  bool positional_encoding = true;
  int octaves = 6;
};

struct ImageFitActions {
  std::optional<ImageFitConfig> start;  // (re)start with this config
  std::optional<bool> set_running;
};

void draw_image_fit_window(ImageFitPanelState& s, const ImageFitSnapshot& snap, ImTextureID target,
                           ImTextureID reconstruction, ImageFitActions& out);

}  // namespace pleno::ui
