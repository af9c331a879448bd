#pragma once
// The "Bake for fly-through" panel: options, Bake / Cancel, progress with ETA, the result or the
// error, and the Baked render mode's level of detail. A plain function over explicit state
// (docs/ARCHITECTURE.md section 3); what the user asked for comes back in BakePanelActions.
#include <string>

#include "ui/baked_runner.h"

namespace pleno::ui {

struct BakePanelState {
  std::string out_path = "runs/baked.glb";
  int triangles = 50000;
  int texture_size = 2048;
  int degree = BakeOptions{}.degree;
  int draw_degree = 2;  // view-dependent terms drawn (<= the scene's)
};

struct BakePanelActions {
  bool start = false, cancel = false;
};

struct BakePanelInfo {
  const BakeStatus* status = nullptr;
  bool has_model = false;
  bool has_baked = false;
  long long baked_triangles = 0;
  int baked_degree = 0;
};

void draw_bake_panel(BakePanelState& s, const BakePanelInfo& info, BakePanelActions& out);

}  // namespace pleno::ui
