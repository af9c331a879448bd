#include "ui/image_fit_panel.h"

#include <imgui_stdlib.h>

#include <algorithm>

#include "ui/plot.h"

namespace pleno::ui {

void draw_image_fit_window(ImageFitPanelState& s, const ImageFitSnapshot& snap, ImTextureID target,
                           ImTextureID reconstruction, ImageFitActions& out) {
  ImGui::SetNextWindowSize(ImVec2(620, 560), ImGuiCond_Appearing);
  if (!ImGui::Begin("Image fitting (2D exercise)", &s.open, ImGuiWindowFlags_NoSavedSettings)) {
    ImGui::End();
    return;
  }
  ImGui::SetNextItemWidth(-160);
  ImGui::InputTextWithHint("image", "empty: first training view", &s.image_path);
  ImGui::Checkbox("positional encoding", &s.positional_encoding);
  if (s.positional_encoding) {
    ImGui::SameLine();
    ImGui::SetNextItemWidth(120);
    ImGui::SliderInt("octaves L", &s.octaves, 1, 12);
  }
  if (ImGui::Button("Start")) {
    ImageFitConfig c;
    c.encoding = s.positional_encoding ? FitEncoding::kFrequency : FitEncoding::kNone;
    c.pe_octaves = s.octaves;
    out.start = c;
  }
  ImGui::SameLine();
  if (snap.running) {
    if (ImGui::Button("Pause")) out.set_running = false;
  } else if (snap.target) {
    if (ImGui::Button("Resume")) out.set_running = true;
  }
  if (!snap.label.empty()) {
    ImGui::SameLine();
    ImGui::Text("%s: iteration %lld, %.1f s, PSNR %.2f dB", snap.label.c_str(), (long long)snap.iteration, snap.seconds,
                snap.psnr);
  }
  if (!snap.error.empty()) ImGui::TextColored(ImVec4(1.0f, 0.42f, 0.38f, 1.0f), "error: %s", snap.error.c_str());
  if (snap.target) {
    const float w = std::max(64.0f, (ImGui::GetContentRegionAvail().x - 8) * 0.5f);
    const float h = w * float(snap.target->height) / float(std::max(1, snap.target->width));
    ImGui::Image(target, ImVec2(w, h));
    ImGui::SameLine();
    if (snap.reconstruction) ImGui::Image(reconstruction, ImVec2(w, h));
    ImGui::TextDisabled("target");
    ImGui::SameLine(w + 16);
    ImGui::TextDisabled("reconstruction");
    std::vector<PlotSeries> series(1);
    series[0].label = snap.label;
    series[0].x = snap.curve_seconds;
    series[0].y = snap.curve_psnr;
    series[0].color = IM_COL32(90, 170, 250, 255);
    if (!snap.previous_psnr.empty()) {
      PlotSeries prev;
      prev.label = snap.previous_label + " (previous)";
      prev.x = snap.previous_seconds;
      prev.y = snap.previous_psnr;
      prev.color = IM_COL32(200, 200, 200, 160);
      series.push_back(std::move(prev));
    }
    PlotOptions po;
    po.height = 150;
    po.x_label = "seconds";
    draw_plot("fit_psnr", series, po);
  } else {
    ImGui::TextDisabled("Start fits a coordinate MLP (x, y) -> RGB to the image; compare with and without PE.");
  }
  ImGui::End();
}

}  // namespace pleno::ui
