#include "ui/panels.h"

#include <imgui_stdlib.h>

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "ui/display_path.h"
#include "ui/plot.h"

namespace pleno::ui {

namespace {
constexpr ImU32 kLossColor = IM_COL32(240, 170, 60, 255);
constexpr ImU32 kTrainColor = IM_COL32(90, 170, 250, 255);
constexpr ImU32 kTestColor = IM_COL32(120, 230, 120, 255);
const ImVec4 kErrorText{1.0f, 0.42f, 0.38f, 1.0f};
const ImVec4 kDimText{0.65f, 0.68f, 0.74f, 1.0f};

// A labelled separator (ImGui 1.86 has no SeparatorText).
void section(const char* title) {
  ImGui::Spacing();
  ImGui::TextColored(ImVec4(0.55f, 0.75f, 1.0f, 1.0f), "%s", title);
  ImGui::Separator();
}

void help_marker(const char* text) {
  ImGui::SameLine();
  ImGui::TextDisabled("(?)");
  if (ImGui::IsItemHovered()) ImGui::SetTooltip("%s", text);
}
}  // namespace

const char* render_mode_label(RenderMode m) {
  switch (m) {
    case RenderMode::kRgb: return "RGB";
    case RenderMode::kDepth: return "Depth";
    case RenderMode::kOpacity: return "Opacity";
    case RenderMode::kNormals: return "Normals (density gradient)";
    case RenderMode::kSamples: return "Samples per pixel";
    case RenderMode::kError: return "Error vs ground truth";
    case RenderMode::kOccupancy: return "Occupancy grid";
    case RenderMode::kBaked: return "Baked (GL mesh)";
  }
  return "?";
}

const char* render_mode_key(RenderMode m) {
  switch (m) {
    case RenderMode::kRgb: return "rgb";
    case RenderMode::kDepth: return "depth";
    case RenderMode::kOpacity: return "opacity";
    case RenderMode::kNormals: return "normals";
    case RenderMode::kSamples: return "samples";
    case RenderMode::kError: return "error";
    case RenderMode::kOccupancy: return "occupancy";
    case RenderMode::kBaked: return "baked";
  }
  return "?";
}

std::optional<RenderMode> render_mode_from_key(const std::string& key) {
  for (int i = 0; i < kRenderModeCount; ++i)
    if (key == render_mode_key(RenderMode(i))) return RenderMode(i);
  return std::nullopt;
}

void draw_training_curves(const TrainingPanelState& s, const SessionState& st, float height) {
  std::vector<PlotSeries> loss(1), psnr(2);
  loss[0].label = "train loss";
  loss[0].color = kLossColor;
  psnr[0].label = "train PSNR";
  psnr[0].color = kTrainColor;
  psnr[1].label = "test PSNR";
  psnr[1].color = kTestColor;
  psnr[1].markers = true;
  // Train loss/PSNR of single batches are noisy: show a running mean over ~1% of the history.
  const size_t n = st.history.size();
  const size_t win = std::max<size_t>(1, n / 100);
  double acc_loss = 0, acc_psnr = 0;
  for (size_t i = 0; i < n; ++i) {
    const HistoryPoint& h = st.history[i];
    acc_loss += h.loss;
    acc_psnr += h.train_psnr;
    if (i >= win) {
      acc_loss -= st.history[i - win].loss;
      acc_psnr -= st.history[i - win].train_psnr;
    }
    const size_t k = std::min(win, i + 1);
    const float x = s.x_axis_steps ? float(h.step) : float(h.seconds);
    loss[0].x.push_back(x);
    loss[0].y.push_back(float(acc_loss / k));
    psnr[0].x.push_back(x);
    psnr[0].y.push_back(float(acc_psnr / k));
    if (std::isfinite(h.test_psnr)) {
      psnr[1].x.push_back(x);
      psnr[1].y.push_back(float(h.test_psnr));
    }
  }
  PlotOptions po;
  po.height = height;
  po.x_label = s.x_axis_steps ? "step" : "seconds";
  po.log_y = true;
  draw_plot("loss", loss, po);
  po.log_y = false;
  draw_plot("psnr", psnr, po);
}

void draw_training_panel(TrainingPanelState& s, const SessionState& st, UiActions& out) {
  if (!s.options_loaded && st.dataset) {
    s.options = st.options;
    s.options_loaded = true;
  }
  // Status line.
  const bool have = st.dataset != nullptr;
  // Paths in the texts shown relative to the working folder or ~ (ui/display_path.h).
  if (st.busy) ImGui::TextColored(kDimText, "%s", shown_paths(st.message).c_str());
  else if (!have) ImGui::TextColored(kDimText, "no dataset loaded");
  else ImGui::Text("%s", shown_paths(st.dataset_source).c_str());

  ImGui::BeginDisabled(!have);
  if (st.training) {
    if (ImGui::Button("Pause", ImVec2(70, 0))) out.set_training = false;
  } else {
    if (ImGui::Button("Train", ImVec2(70, 0))) out.set_training = true;
  }
  ImGui::SameLine();
  if (ImGui::Button("Step")) out.step = true;
  ImGui::SameLine();
  if (ImGui::Button("Reset")) out.reset = true;
  ImGui::EndDisabled();
  ImGui::SameLine();
  ImGui::TextColored(kDimText, "[space]");

  ImGui::Text("step %lld   %.1f s", (long long)st.step, st.train_seconds);
  if (st.history.empty()) {
    // A fresh or loaded model: nothing measured yet, rather than zeros that read as results.
    ImGui::TextColored(kDimText, "loss -   PSNR -   (no step yet this session)");
  } else {
    ImGui::Text("loss %.5f   PSNR %.2f dB", st.last_loss, st.last_psnr);
    if (st.last_test_psnr > 0) ImGui::Text("test PSNR %.2f dB", st.last_test_psnr);
    ImGui::Text("%.2f M samples/s   %.1f samples/ray", st.samples_per_second * 1e-6, st.samples_per_ray);
  }
  if (st.skipped_steps > 0) ImGui::TextColored(kErrorText, "%lld steps skipped (non-finite)", (long long)st.skipped_steps);
  if (!st.error.empty()) {
    ImGui::PushStyleColor(ImGuiCol_Text, kErrorText);
    ImGui::TextWrapped("error: %s", shown_paths(st.error).c_str());
    ImGui::PopStyleColor();
  } else if (!st.message.empty() && !st.busy) {
    ImGui::TextColored(kDimText, "%s", shown_paths(st.message).c_str());
  }

  ImGui::SliderFloat("CPU for training", &s.share, 0.05f, 1.0f, "%.2f");
  help_marker(
      "Fraction of the time the training thread runs; the rest is left to rendering the view. While the camera "
      "moves, and until the view has refined to full resolution after it stops, rendering takes at least half.");

  if (ImGui::CollapsingHeader("Curves", ImGuiTreeNodeFlags_DefaultOpen)) {
    ImGui::Checkbox("x axis: steps", &s.x_axis_steps);
    draw_training_curves(s, st, 120);
  }

  if (ImGui::CollapsingHeader("Data", ImGuiTreeNodeFlags_DefaultOpen)) {
    ImGui::SetNextItemWidth(-70);
    const bool enter = ImGui::InputText("##dataset", &s.dataset_path, ImGuiInputTextFlags_EnterReturnsTrue);
    ImGui::SameLine();
    if ((ImGui::Button("Load##ds") || enter) && !s.dataset_path.empty()) {
      out.load_dataset = s.dataset_path;
      s.options_loaded = false;
    }
    ImGui::TextColored(kDimText, "folder, transforms.json or builtin:default; or drop it here");
    ImGui::SetNextItemWidth(-110);
    ImGui::InputText("##snapshot", &s.snapshot_path);
    ImGui::SameLine();
    ImGui::BeginDisabled(!have);
    if (ImGui::Button("Save")) out.save_snapshot = s.snapshot_path;
    ImGui::EndDisabled();
    ImGui::SameLine();
    if (ImGui::Button("Open")) out.load_snapshot = s.snapshot_path;
  }

  if (ImGui::CollapsingHeader("Model and training")) {
    TrainerOptions& o = s.options;
    ImGui::Text("model: %s", o.model.c_str());
    {
      // How world space maps onto the field (core/nerf/scene_choice.h); the trainer's decision
      // for auto is printed in its resolved configuration.
      const std::vector<std::string> kinds = scene_kinds();
      int k = int(std::find(kinds.begin(), kinds.end(), o.scene) - kinds.begin());
      if (k >= int(kinds.size())) k = 0;
      if (ImGui::BeginCombo("scene", kinds[size_t(k)].c_str())) {
        for (size_t i = 0; i < kinds.size(); ++i)
          if (ImGui::Selectable(kinds[i].c_str(), int(i) == k)) o.scene = kinds[i];
        ImGui::EndCombo();
      }
      if (st.model) ImGui::TextColored(kDimText, "training as: %s", st.model->space().type.c_str());
    }
    int batch_log2 = int(std::lround(std::log2(double(std::max<int64_t>(1, o.target_samples)))));
    if (ImGui::SliderInt("samples/step (2^n)", &batch_log2, 12, 20)) o.target_samples = int64_t(1) << batch_log2;
    ImGui::SliderFloat("learning rate", &o.lr, 1e-4f, 5e-2f, "%.4f", ImGuiSliderFlags_Logarithmic);
    ImGui::SliderInt("occupancy grid", &o.occupancy_resolution, 32, 256);
    ImGui::SliderInt("max samples/ray", &o.max_samples_per_ray, 64, 2048);
    ImGui::Checkbox("random background", &o.random_background);
    int seed = int(o.seed);
    if (ImGui::InputInt("seed", &seed)) o.seed = uint64_t(std::max(0, seed));
    ImGui::BeginDisabled(!have);
    if (ImGui::Button("Apply (restarts training)")) out.apply_options = o;
    ImGui::EndDisabled();
    ImGui::Separator();
    bool eval_changed = ImGui::SliderFloat("test eval every (s)", &s.eval_seconds, 0.0f, 30.0f, "%.1f");
    eval_changed |= ImGui::SliderInt("test views", &s.eval_views, 1, 16);
    if (eval_changed) out.set_eval = std::make_pair(double(s.eval_seconds), s.eval_views);
  }
}

void draw_view_panel(ViewSettings& v, const ViewPanelInfo& info, UiActions& out) {
  int mode = int(v.mode);
  ImGui::SetNextItemWidth(-80);
  if (ImGui::BeginCombo("mode", render_mode_label(v.mode))) {
    for (int i = 0; i < kRenderModeCount; ++i) {
      char label[64];
      std::snprintf(label, sizeof(label), "%d  %s", i + 1, render_mode_label(RenderMode(i)));
      if (ImGui::Selectable(label, mode == i)) v.mode = RenderMode(i);
    }
    ImGui::EndCombo();
  }
  if (v.mode == RenderMode::kDepth) {
    ImGui::Checkbox("auto range", &v.auto_depth_range);
    ImGui::BeginDisabled(v.auto_depth_range);
    ImGui::DragFloatRange2("depth", &v.depth_lo, &v.depth_hi, 0.01f, 0.0f, 100.0f, "%.2f");
    ImGui::EndDisabled();
  }
  if (v.mode == RenderMode::kError) {
    ImGui::SliderFloat("error gain", &v.error_gain, 1.0f, 16.0f, "%.1f");
    if (info.snap.index < 0) ImGui::TextColored(kErrorText, "snap to a dataset view to see the error");
  }

  section("Camera");
  bool fly = info.fly;
  if (ImGui::Checkbox("fly mode [F]", &fly)) out.fly = fly;
  if (info.fly) {
    ImGui::SameLine();
    ImGui::TextColored(kDimText, "speed %.2f (wheel)", info.fly_speed);
  }
  float fov_deg = float(info.fov_y * 180.0 / M_PI);
  if (ImGui::SliderFloat("FOV", &fov_deg, 10.0f, 120.0f, "%.0f deg")) out.fov = fov_deg * M_PI / 180.0;
  if (ImGui::Button("Reset [R]")) out.reset_camera = true;
  ImGui::SameLine();
  ImGui::Checkbox("cameras", &v.show_cameras);
  ImGui::SameLine();
  ImGui::Checkbox("box", &v.show_box);
  ImGui::SameLine();
  ImGui::Checkbox("Point cloud", &v.show_points);
  if (info.points > 0 && v.show_points) {
    ImGui::SameLine();
    ImGui::TextColored(kDimText, "%zu", info.points);
  }
  if (!info.points_error.empty()) {
    ImGui::PushStyleColor(ImGuiCol_Text, ImVec4(1.0f, 0.45f, 0.4f, 1.0f));
    ImGui::TextWrapped("point cloud: %s", info.points_error.c_str());
    ImGui::PopStyleColor();
  }
  ImGui::TextColored(kDimText, info.fly ? "WASD move, Q/E down/up, drag to look, shift fast"
                                        : "drag rotate, right-drag pan, wheel zoom, click inspect");

  if (info.dataset) {
    int split = info.snap.split;
    if (ImGui::RadioButton("train", split == 0)) out.snap_split = 0;
    ImGui::SameLine();
    if (ImGui::RadioButton("test", split == 1)) out.snap_split = 1;
    ImGui::SameLine();
    if (ImGui::ArrowButton("prev", ImGuiDir_Left)) out.snap_delta = -1;
    ImGui::SameLine();
    if (ImGui::ArrowButton("next", ImGuiDir_Right)) out.snap_delta = +1;
    ImGui::SameLine();
    const auto& views = split == 0 ? info.dataset->train : info.dataset->test;
    if (info.snap.index >= 0 && info.snap.index < int(views.size()))
      ImGui::Text("%s", views[info.snap.index].name.c_str());
    else
      ImGui::TextColored(kDimText, "free  [ ] keys");
    if (info.snap.index >= 0) {
      ImGui::SameLine();
      if (ImGui::SmallButton("free")) out.unsnap = true;
      int t = int(v.truth);
      ImGui::RadioButton("render", &t, 0);
      ImGui::SameLine();
      ImGui::RadioButton("side by side", &t, 1);
      ImGui::SameLine();
      ImGui::RadioButton("blend", &t, 2);
      v.truth = TruthDisplay(t);
      if (v.truth == TruthDisplay::kBlend) ImGui::SliderFloat("truth weight", &v.blend, 0.0f, 1.0f);
    }
  }

  section("Rendering");
  const char* res_labels[] = {"128", "256", "512", "1024", "window"};
  const int res_values[] = {128, 256, 512, 1024, 0};
  int res_index = 2;
  for (int i = 0; i < 5; ++i)
    if (res_values[i] == v.max_resolution) res_index = i;
  ImGui::SetNextItemWidth(110);
  if (ImGui::Combo("resolution", &res_index, res_labels, 5)) v.max_resolution = res_values[res_index];
  ImGui::SetNextItemWidth(110);
  ImGui::SliderFloat("preview fps", &v.target_fps, 2.0f, 60.0f, "%.0f");
  ImGui::SetNextItemWidth(110);
  ImGui::SliderInt("max samples/ray", &v.max_samples_per_ray, 32, 1024);
  ImGui::Checkbox("follow training", &v.follow_training);
  help_marker("Re-render every model the trainer publishes; off keeps the current one still.");
  if (info.frame) {
    const RenderFrame& f = *info.frame;
    ImGui::Text("%dx%d (1/%.1f)  %s", f.width, f.height, f.downscale,
                f.refined ? "refined" : (f.complete ? "refining" : "rendering"));
    ImGui::Text("preview %.1f fps, %.2f Mpx/s", info.render.preview_fps, info.render.pixels_per_second * 1e-6);
    if (info.render.last_refine_seconds > 0) ImGui::Text("full res after stop: %.2f s", info.render.last_refine_seconds);
  }
  if (info.frame_times && info.frame_times->count() > 0)
    ImGui::Text("UI frame %.1f ms median, %.1f ms p99", info.frame_work->median() * 1e3, info.frame_work->p99() * 1e3);
  if (info.frame_times && info.frame_times->count() > 0 && ImGui::IsItemHovered())
    ImGui::SetTooltip("time to build and draw one UI frame; frames are paced to 60 Hz while you interact and 12 Hz when "
                      "idle (interval median %.1f ms, p99 %.1f ms)",
                      info.frame_times->median() * 1e3, info.frame_times->p99() * 1e3);
  if (ImGui::Button("Screenshot [P]")) out.screenshot = true;
  help_marker("Writes the window as PNG, and the render as PNG + EXR (RGBA + depth Z).");
  if (!info.last_screenshot.empty()) {
    ImGui::SameLine();
    ImGui::TextColored(kDimText, "%s", shown_paths(info.last_screenshot).c_str());
  }
}

void draw_inspector_panel(InspectState& s, ImTextureID lobe_texture, ImTextureID slice_texture, UiActions& out) {
  if (s.has_ray && s.profile.valid) {
    const RayProfile& p = s.profile;
    ImGui::Text("ray at pixel (%.0f, %.0f)", s.pixel.x(), s.pixel.y());
    ImGui::SameLine();
    if (ImGui::SmallButton("clear")) out.clear_inspection = true;
    ImGui::Text("opacity %.3f   depth %.3f (render %.3f)", p.opacity, p.expected_depth, s.render_depth);
    ImGui::Text("point (%.3f, %.3f, %.3f)", p.point.x(), p.point.y(), p.point.z());
    std::vector<PlotSeries> series(3);
    series[0].label = "sigma";
    series[0].color = IM_COL32(250, 120, 90, 255);
    series[0].normalise = true;
    series[1].label = "T";
    series[1].color = IM_COL32(110, 190, 255, 255);
    series[2].label = "w";
    series[2].color = IM_COL32(140, 235, 120, 255);
    series[2].normalise = true;
    for (size_t i = 0; i < p.t.size(); ++i) {
      for (auto& ser : series) ser.x.push_back(p.t[i]);
      series[0].y.push_back(p.sigma[i]);
      series[1].y.push_back(p.transmittance[i]);
      series[2].y.push_back(p.weight[i]);
    }
    PlotOptions po;
    po.height = 150;
    po.x_label = "t";
    po.y_lo = 0;
    po.y_hi = 1.05f;
    po.x_markers.push_back({p.expected_depth, IM_COL32(255, 255, 255, 200)});
    draw_plot("ray", series, po);
    if (s.lobe.valid) {
      ImGui::Text("radiance lobe (sigma %.2f)", s.lobe.sigma);
      ImGui::SameLine();
      ImGui::Checkbox("in scene", &s.lobe_in_scene);
      const float w = ImGui::GetContentRegionAvail().x;
      ImGui::Image(lobe_texture, ImVec2(w, w * 0.5f));
      ImGui::TextColored(kDimText, "lat-long: x azimuth 0..360, y polar from +z");
      if (s.lobe_in_scene) ImGui::SliderFloat("lobe size", &s.lobe_scale, 0.2f, 4.0f, "%.1f");
    }
  } else {
    ImGui::TextColored(kDimText, "click the view to inspect a ray");
  }
  section("Density slice");
  ImGui::Checkbox("show slice", &s.slice_on);
  if (s.slice_on) {
    ImGui::SameLine();
    ImGui::RadioButton("x", &s.slice_axis, 0);
    ImGui::SameLine();
    ImGui::RadioButton("y", &s.slice_axis, 1);
    ImGui::SameLine();
    ImGui::RadioButton("z", &s.slice_axis, 2);
    ImGui::SameLine();
    ImGui::Checkbox("log", &s.slice_log);
    ImGui::SliderFloat("position", &s.slice_offset, 0.0f, 1.0f, "%.3f");
    if (s.slice.valid) {
      const float w = ImGui::GetContentRegionAvail().x;
      const float h = w * float(s.slice.height) / float(std::max(1, s.slice.width));
      ImGui::Image(slice_texture, ImVec2(w, h));
      ImGui::TextColored(kDimText, "max sigma %.1f; drag the slider to move the plane", s.slice.max_sigma);
    }
  }
}

}  // namespace pleno::ui
