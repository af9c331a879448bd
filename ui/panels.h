#pragma once
// The viewer's ImGui panels: plain functions over explicit state. Each draws into the current
// ImGui window and reports what the user asked for in `out`; none of them changes the session,
// the camera or GL state itself.
#include <imgui.h>

#include "core/nerf/session.h"
#include "ui/frame_stats.h"
#include "ui/render_worker.h"
#include "ui/viewer_state.h"

namespace pleno::ui {

// Start/pause/step/reset, dataset and snapshot paths, hyper-parameters, errors and curves.
void draw_training_panel(TrainingPanelState& s, const SessionState& st, UiActions& out);
// Loss and PSNR against wall-clock seconds (or steps).
void draw_training_curves(const TrainingPanelState& s, const SessionState& st, float height);

struct ViewPanelInfo {
  const Dataset* dataset = nullptr;
  SnapState snap;
  bool fly = false;
  double fov_y = 0.7;
  double fly_speed = 1;
  RenderStats render;
  const RenderFrame* frame = nullptr;
  const FrameStats* frame_times = nullptr;  // UI frame intervals
  const FrameStats* frame_work = nullptr;   // UI busy time per frame
  std::string last_screenshot;
  size_t points = 0;         // the dataset's sparse point cloud (0: none)
  std::string points_error;  // why its PLY did not load
};
// Render mode, ground-truth comparison, camera controls, snapping and timings.
void draw_view_panel(ViewSettings& v, const ViewPanelInfo& info, UiActions& out);

// The ray profile, the radiance lobe (lat-long map) and the density slice.
void draw_inspector_panel(InspectState& s, ImTextureID lobe_texture, ImTextureID slice_texture, UiActions& out);

}  // namespace pleno::ui
