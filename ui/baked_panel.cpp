#include "ui/baked_panel.h"

#include <imgui.h>
#include <imgui_stdlib.h>

#include <algorithm>
#include <cstdio>

namespace pleno::ui {

void draw_bake_panel(BakePanelState& s, const BakePanelInfo& info, BakePanelActions& out) {
  const BakeStatus* st = info.status;
  const bool running = st && st->running;
  ImGui::BeginDisabled(running);
  ImGui::InputText("output .glb", &s.out_path);
  ImGui::SliderInt("triangles", &s.triangles, 5000, 1000000, "%d", ImGuiSliderFlags_Logarithmic);
  int size_log2 = 0;
  while ((1 << (size_log2 + 1)) <= s.texture_size) ++size_log2;
  if (ImGui::SliderInt("texture (2^n)", &size_log2, 8, 13)) s.texture_size = 1 << size_log2;
  ImGui::SliderInt("view degree", &s.degree, 0, 2);
  ImGui::EndDisabled();
  if (!running) {
    ImGui::BeginDisabled(!info.has_model);
    if (ImGui::Button("Bake for fly-through")) out.start = true;
    ImGui::EndDisabled();
    if (!info.has_model) {
      ImGui::SameLine();
      ImGui::TextDisabled("no model yet");
    }
  } else {
    if (ImGui::Button("Cancel bake")) out.cancel = true;
    char buf[128];
    if (st->eta >= 0)
      std::snprintf(buf, sizeof(buf), "%s  %.0f s, ETA %.0f s", st->stage.c_str(), st->elapsed, st->eta);
    else
      std::snprintf(buf, sizeof(buf), "%s  %.0f s", st->stage.c_str(), st->elapsed);
    ImGui::ProgressBar(float(std::clamp(st->fraction, 0.0, 1.0)), ImVec2(-1, 0), buf);
  }
  if (st && !st->running && st->serial > 0) {
    if (!st->error.empty())
      ImGui::TextColored(ImVec4(1.0f, 0.45f, 0.4f, 1), "bake failed: %s", st->error.c_str());
    else if (st->cancelled)
      ImGui::TextDisabled("bake cancelled");
    else
      ImGui::TextWrapped("baked %lld triangles in %.1f s: %s", (long long)st->stats.triangles, st->elapsed,
                         st->out_path.c_str());
  }
  if (info.has_baked) {
    ImGui::Text("baked scene: %lld triangles, degree %d", info.baked_triangles, info.baked_degree);
    ImGui::SliderInt("drawn degree", &s.draw_degree, 0, 2);
    ImGui::TextDisabled("render mode 8 (Baked) draws it; 1 (RGB) the field");
  }
}

}  // namespace pleno::ui
