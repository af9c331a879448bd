#include "ui/import_panel.h"

#include <imgui.h>
#include <imgui_stdlib.h>

#include "core/util/log.h"

namespace pleno::ui {

ImportOptions import_options_from_panel(const ImportPanelState& s) {
  ImportOptions o;
  o.input = s.input;
  o.out_dir = s.out_dir.empty() ? default_import_dir(s.input) : s.out_dir;
  o.downscale = s.downscale < 1 ? 1 : s.downscale;
  o.matcher = s.matcher == 1 ? ImportMatcher::kExhaustive : s.matcher == 2 ? ImportMatcher::kSequential : ImportMatcher::kAuto;
  return o;
}

void draw_import_panel(ImportPanelState& s, const ImportStatus& st, ImportPanelActions& out) {
  ImGui::TextWrapped("Photos (a folder of JPEG/PNG) or a video: COLMAP computes the cameras, then training starts. "
                     "Drop a folder or video on the window, or type it here.");
  ImGui::BeginDisabled(st.running);
  ImGui::InputText("input", &s.input);
  ImGui::InputText("dataset folder", &s.out_dir);
  if (s.out_dir.empty() && !s.input.empty()) ImGui::TextDisabled("default: %s", default_import_dir(s.input).c_str());
  ImGui::SliderInt("downscale", &s.downscale, 1, 8);
  ImGui::Combo("matcher", &s.matcher, "auto\0exhaustive\0sequential\0");
  ImGui::EndDisabled();
  if (!st.running) {
    ImGui::BeginDisabled(s.input.empty());
    if (ImGui::Button("Import")) out.start = true;
    ImGui::EndDisabled();
  } else if (ImGui::Button("Cancel import")) {
    out.cancel = true;
  }
  for (const std::string& line : st.done) ImGui::BulletText("%s", line.c_str());
  if (st.running) {
    const ImportProgress& p = st.progress;
    const std::string label =
        p.name.empty() ? std::string("starting")
                       : strprintf("[%d/%d] %s%s%s", p.stage, p.stage_count, p.name.c_str(),
                                   p.detail.empty() ? "" : (": " + p.detail).c_str(),
                                   p.eta >= 0 ? strprintf(", ETA %.0f s", p.eta).c_str() : "");
    ImGui::ProgressBar(p.fraction >= 0 ? float(p.fraction) : 0.0f, ImVec2(-1, 0), label.c_str());
  }
  if (st.registered > 0) ImGui::Text("%zu of %zu images registered, %zu points", st.registered, st.images, st.points);
  if (!st.error.empty()) {
    ImGui::PushStyleColor(ImGuiCol_Text, ImVec4(1.0f, 0.45f, 0.4f, 1.0f));
    ImGui::TextWrapped("import failed: %s", st.error.c_str());
    ImGui::PopStyleColor();
  } else if (st.finished && st.cancelled) {
    ImGui::TextDisabled("import cancelled");
  } else if (st.finished) {
    ImGui::TextDisabled("imported into %s", st.out_dir.c_str());
  }
}

}  // namespace pleno::ui
