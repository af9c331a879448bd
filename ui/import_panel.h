#pragma once
// The viewer's import window: the input (a folder of photos or a video; dropping one on the
// window fills it and starts), the dataset folder, Import / Cancel, the stages with a progress bar
// and ETA, and the failure message. A plain function over explicit state (docs/ARCHITECTURE.md
// section 3); what it wants done comes back in ImportPanelActions.
#include <string>

#include "ui/import_runner.h"

namespace pleno::ui {

struct ImportPanelState {
  bool open = false;
  std::string input, out_dir;
  int downscale = 1;
  int matcher = 0;  // 0 auto, 1 exhaustive, 2 sequential
};

struct ImportPanelActions {
  bool start = false, cancel = false;
};

void draw_import_panel(ImportPanelState& s, const ImportStatus& st, ImportPanelActions& out);

// The options the panel's fields describe.
ImportOptions import_options_from_panel(const ImportPanelState& s);

}  // namespace pleno::ui
