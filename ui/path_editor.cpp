#include "ui/path_editor.h"

#include <imgui.h>
#include <imgui_stdlib.h>

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "core/util/error.h"

namespace pleno::ui {

namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = kPi / 180.0;
const ImVec4 kErrorText{1.0f, 0.42f, 0.38f, 1.0f};
const ImVec4 kDimText{0.65f, 0.68f, 0.74f, 1.0f};
const ImVec4 kOkText{0.55f, 0.9f, 0.55f, 1.0f};

// Messages can be long (a path and an OS error): wrapped at the window edge.
void wrapped(const ImVec4& color, const std::string& text) {
  ImGui::PushTextWrapPos(0.0f);
  ImGui::TextColored(color, "%s", text.c_str());
  ImGui::PopTextWrapPos();
}

void section(const char* title) {
  ImGui::Spacing();
  ImGui::TextColored(ImVec4(0.55f, 0.75f, 1.0f, 1.0f), "%s", title);
  ImGui::Separator();
}

double key_span(const CameraPath& p) {
  return p.keys.size() > 1 ? p.keys.back().time - p.keys.front().time : 0.0;
}

std::string format_clock(double s) {
  if (!std::isfinite(s) || s < 0) return "?";
  const long t = std::lround(s);
  char buf[32];
  if (t >= 3600)
    std::snprintf(buf, sizeof(buf), "%ld:%02ld:%02ld", t / 3600, (t / 60) % 60, t % 60);
  else
    std::snprintf(buf, sizeof(buf), "%ld:%02ld", t / 60, t % 60);
  return buf;
}

void draw_keys(PathEditorState& s, PathEditorActions& out) {
  CameraPath& p = s.path;
  const bool has_sel = s.selected >= 0 && s.selected < int(p.keys.size());
  if (ImGui::Button("Add key from view")) out.add_key = true;
  ImGui::SameLine();
  ImGui::BeginDisabled(!has_sel);
  if (ImGui::Button("Set to view")) out.set_key_to_view = true;
  ImGui::SameLine();
  if (ImGui::Button("Delete")) out.delete_key = true;
  ImGui::SameLine();
  if (ImGui::ArrowButton("key_up", ImGuiDir_Up)) out.move = -1;
  ImGui::SameLine();
  if (ImGui::ArrowButton("key_down", ImGuiDir_Down)) out.move = +1;
  ImGui::EndDisabled();
  const float rows = float(std::clamp<size_t>(p.keys.size(), 3, 7));
  if (ImGui::BeginListBox("##keys", ImVec2(-1, rows * ImGui::GetTextLineHeightWithSpacing() + 4))) {
    for (int i = 0; i < int(p.keys.size()); ++i) {
      const CameraKey& k = p.keys[size_t(i)];
      char label[128];
      std::snprintf(label, sizeof(label), "key %d   t %.2f s   fov %.1f   (%.2f, %.2f, %.2f)", i, k.time,
                    k.fov_y / kDeg, k.position.x(), k.position.y(), k.position.z());
      if (ImGui::Selectable(label, i == s.selected)) {
        s.selected = i;
        s.listed_selected = i;
        out.go_to_key = true;
      }
      // A selection made elsewhere (the script, a new key) scrolls into view once.
      if (i == s.selected && s.listed_selected != s.selected) {
        ImGui::SetScrollHereY();
        s.listed_selected = s.selected;
      }
    }
    ImGui::EndListBox();
  }
  if (p.keys.empty()) ImGui::TextColored(kDimText, "no keys: add the current view, or generate a path");
  if (has_sel) {
    CameraKey& k = p.keys[size_t(s.selected)];
    double time = k.time;
    if (ImGui::InputDouble("time (s)", &time, 0.1, 1.0, "%.3f", ImGuiInputTextFlags_EnterReturnsTrue)) {
      try {
        path_set_key_time(s, s.selected, time);
      } catch (const std::exception& e) {
        s.message = e.what();
        s.message_error = true;
      }
    }
    float pos[3] = {float(k.position.x()), float(k.position.y()), float(k.position.z())};
    if (ImGui::DragFloat3("position", pos, 0.01f)) {
      k.position = Eigen::Vector3d(pos[0], pos[1], pos[2]);
      path_changed(s);
    }
    float fov = float(k.fov_y / kDeg);
    if (ImGui::SliderFloat("fov (deg)", &fov, 5.0f, 150.0f, "%.1f")) {
      k.fov_y = double(fov) * kDeg;
      path_changed(s);
    }
  }
  ImGui::InputFloat("new key after (s)", &s.new_key_seconds, 0.1f, 1.0f, "%.2f");
  s.new_key_seconds = std::max(0.01f, s.new_key_seconds);
  bool loop = p.loop;
  if (ImGui::Checkbox("loop", &loop)) path_set_loop(s, loop);
  ImGui::SameLine();
  if (ImGui::Checkbox("constant speed", &p.constant_speed)) path_changed(s);
  if (p.loop) {
    ImGui::SameLine();
    ImGui::SetNextItemWidth(70);
    double gap = s.loop_gap;
    if (ImGui::InputDouble("back to key 0 (s)", &gap, 0, 0, "%.2f", ImGuiInputTextFlags_EnterReturnsTrue) && gap > 0) {
      s.loop_gap = gap;
      path_changed(s);
    }
  }
}

void draw_generate_and_file(PathEditorState& s, const PathEditorInfo& info, PathEditorActions& out) {
  section("Generate (replaces the keys)");
  const char* kinds[] = {"orbit around the view target", "spiral (forward-facing)", "along the training cameras"};
  ImGui::Combo("kind", &s.generator, kinds, 3);
  ImGui::InputInt("keys", &s.generate_keys);
  s.generate_keys = std::clamp(s.generate_keys, s.generator == int(PathGenerator::kTrainingCameras) ? 0 : 2, 10000);
  ImGui::InputFloat("seconds", &s.generate_seconds, 1.0f, 5.0f, "%.1f");
  s.generate_seconds = std::max(0.1f, s.generate_seconds);
  if (s.generator == int(PathGenerator::kOrbit))
    ImGui::SliderFloat("elevation (deg)", &s.orbit_elevation_deg, -80, 80, "%.0f");
  ImGui::BeginDisabled(s.generator != int(PathGenerator::kOrbit) && !info.has_dataset);
  if (ImGui::Button("Generate")) out.generate = true;
  ImGui::EndDisabled();
  ImGui::SameLine();
  if (ImGui::Button("Clear keys")) out.clear = true;

  section("File");
  ImGui::InputText("path file", &s.file);
  const char* formats[] = {"Pleno", "nerfstudio", "instant-ngp"};
  ImGui::Combo("save as", &s.save_format, formats, 3);
  if (ImGui::Button("Load")) out.load = true;
  ImGui::SameLine();
  if (ImGui::Button("Save")) out.save = true;
  ImGui::SameLine();
  ImGui::TextColored(kDimText, "(loads Pleno, nerfstudio, instant-ngp)");
}

void draw_preview(PathEditorState& s, PathEditorActions& out) {
  section("Preview");
  const PathSpline* spline = path_spline(s);
  if (!spline) {
    wrapped(kDimText, s.path.keys.empty() ? std::string("no path yet") : s.spline_error);
    return;
  }
  const double d = spline->duration();
  float t = float(std::clamp(s.t, 0.0, d));
  ImGui::BeginDisabled(d <= 0);
  if (ImGui::SliderFloat("t (s)", &t, 0.0f, float(std::max(d, 1e-3)), "%.2f")) {
    s.t = t;
    out.scrubbed = true;
  }
  ImGui::EndDisabled();
  if (s.playing) {
    if (ImGui::Button("Stop", ImVec2(70, 0))) out.play = false;
  } else {
    if (ImGui::Button("Play", ImVec2(70, 0))) out.play = true;
  }
  ImGui::SameLine();
  if (ImGui::Checkbox("view follows", &s.preview) && s.preview) out.scrubbed = true;
  ImGui::SameLine();
  ImGui::Checkbox("draw in scene", &s.show_in_scene);
  ImGui::TextColored(kDimText, "%zu keys, %.2f s, length %.2f%s", s.path.keys.size(), d, spline->length(),
                     s.path.loop ? ", loop" : "");
}

void draw_render(PathEditorState& s, const PathEditorInfo& info, PathEditorActions& out) {
  section("Render video");
  PathRenderSettings& r = s.render;
  ImGui::InputText("output", &r.out);
  const bool video = is_video_path(r.out);
  ImGui::TextColored(kDimText, "%s", video ? "an .mp4 (H.264, ffmpeg): rgb only" : "a folder of frames");
  int size[2] = {r.width, r.height};
  if (ImGui::InputInt2("width, height", size)) {
    r.width = std::clamp(size[0], 1, 16384);
    r.height = std::clamp(size[1], 1, 16384);
  }
  ImGui::InputFloat("fps", &r.fps, 1.0f, 10.0f, "%.2f");
  r.fps = std::clamp(r.fps, 0.01f, 1000.0f);
  ImGui::InputInt("samples per pixel", &r.spp);
  r.spp = std::clamp(r.spp, 1, 4096);
  ImGui::BeginDisabled(video);
  const char* names[4] = {"rgb", "depth", "opacity", "normals"};
  for (int m = 0; m < 4; ++m) {
    if (m > 0) ImGui::SameLine();
    ImGui::Checkbox(names[m], &r.modes[m]);
  }
  ImGui::RadioButton("png", &r.format, 0);
  ImGui::SameLine();
  ImGui::RadioButton("exr (modes as channels)", &r.format, 1);
  ImGui::EndDisabled();
  ImGui::Checkbox("pause training while rendering", &r.pause_training);
  if (!s.path.keys.empty() && s.spline) {
    ImGui::TextColored(kDimText, "%d frames", path_frame_count(s.path, r.fps));
  }
  const RenderJobStatus* job = info.job;
  const bool running = job && job->running;
  ImGui::BeginDisabled(running || !info.has_model || !s.spline);
  if (ImGui::Button("Render")) out.render = true;
  ImGui::EndDisabled();
  ImGui::SameLine();
  ImGui::BeginDisabled(!running);
  if (ImGui::Button("Cancel")) out.cancel = true;
  ImGui::EndDisabled();
  if (job && job->kind != RenderJobStatus::Kind::kNone) {
    const RenderProgress& p = job->progress;
    const float frac = p.total > 0 ? float(p.done) / float(p.total) : 0.0f;
    char overlay[160];
    const int rendered = p.done - p.skipped;
    const double eta = rendered > 0 ? p.seconds_per_frame * (p.total - p.done) : NAN;
    if (running && p.encoding)
      std::snprintf(overlay, sizeof(overlay), "encoding %d frames...", p.total);
    else if (running)
      std::snprintf(overlay, sizeof(overlay), "%d/%d  %s  ETA %s", p.done, p.total, format_clock(p.seconds).c_str(),
                    format_clock(eta).c_str());
    else
      std::snprintf(overlay, sizeof(overlay), "%d/%d", p.done, p.total);
    ImGui::ProgressBar(frac, ImVec2(-1, 0), overlay);
    if (!running && job->finished) {
      const char* what = job->kind == RenderJobStatus::Kind::kStill ? "still" : "render";
      if (!job->error.empty())
        wrapped(kErrorText, std::string(what) + " failed: " + job->error);
      else if (job->cancelled)
        wrapped(kDimText, std::string(what) + " cancelled (frames written so far are kept)");
      else
        wrapped(kOkText, "wrote " + job->output);
    }
  }
  ImGui::InputText("still", &r.still_out);
  ImGui::BeginDisabled(running || !info.has_model);
  if (ImGui::Button("Save still of the view")) out.still = true;
  ImGui::EndDisabled();
}

}  // namespace

void draw_path_editor_panel(PathEditorState& s, const PathEditorInfo& info, PathEditorActions& out) {
  ImGui::PushID("path_editor");
  draw_keys(s, out);
  draw_generate_and_file(s, info, out);
  draw_preview(s, out);
  draw_render(s, info, out);
  if (!s.message.empty()) wrapped(s.message_error ? kErrorText : kDimText, s.message);
  ImGui::PopID();
}

void path_changed(PathEditorState& s) {
  CameraPath& p = s.path;
  if (p.loop) p.loop_duration = key_span(p) + s.loop_gap;
  s.selected = p.keys.empty() ? -1 : std::clamp(s.selected, -1, int(p.keys.size()) - 1);
  ++s.version;
}

const PathSpline* path_spline(PathEditorState& s) {
  if (s.spline_version != s.version) {
    s.spline_version = s.version;
    s.spline.reset();
    s.spline_error.clear();
    try {
      s.spline = std::make_shared<const PathSpline>(s.path);
    } catch (const std::exception& e) {
      s.spline_error = e.what();
    }
  }
  return s.spline.get();
}

int path_insert_key(PathEditorState& s, const Pose& c2w, double fov_y, int after) {
  auto& keys = s.path.keys;
  double time = 0;
  int at = int(keys.size());
  if (!keys.empty()) {
    if (after < 0 || after >= int(keys.size()) - 1) {
      time = keys.back().time + std::max(0.01, double(s.new_key_seconds));
    } else {
      time = 0.5 * (keys[size_t(after)].time + keys[size_t(after) + 1].time);
      at = after + 1;
    }
  }
  keys.insert(keys.begin() + at, CameraKey::from_pose(c2w, fov_y, time));
  s.selected = at;
  path_changed(s);
  return at;
}

void path_delete_key(PathEditorState& s, int index) {
  if (index < 0 || index >= int(s.path.keys.size())) throw Error("camera path: no key " + std::to_string(index));
  s.path.keys.erase(s.path.keys.begin() + index);
  s.selected = s.path.keys.empty() ? -1 : std::min(index, int(s.path.keys.size()) - 1);
  path_changed(s);
}

int path_move_key(PathEditorState& s, int index, int direction) {
  auto& keys = s.path.keys;
  const int other = index + (direction < 0 ? -1 : 1);
  if (index < 0 || index >= int(keys.size()) || other < 0 || other >= int(keys.size())) return index;
  CameraKey& a = keys[size_t(index)];
  CameraKey& b = keys[size_t(other)];
  std::swap(a.position, b.position);
  std::swap(a.rotation, b.rotation);
  std::swap(a.fov_y, b.fov_y);
  s.selected = other;
  path_changed(s);
  return other;
}

void path_set_key_time(PathEditorState& s, int index, double time) {
  auto& keys = s.path.keys;
  if (index < 0 || index >= int(keys.size())) throw Error("camera path: no key " + std::to_string(index));
  if (!std::isfinite(time))
    throw Error("camera path: key " + std::to_string(index) + " time: expected a finite number");
  const double lo = index > 0 ? keys[size_t(index) - 1].time : -INFINITY;
  const double hi = index + 1 < int(keys.size()) ? keys[size_t(index) + 1].time : INFINITY;
  if (!(time > lo && time < hi)) {
    char buf[200];
    std::snprintf(buf, sizeof(buf),
                  "camera path: key %d time %.3f: expected between its neighbours (%.3f, %.3f); "
                  "use the arrows to reorder keys",
                  index, time, lo, hi);
    throw Error(buf);
  }
  keys[size_t(index)].time = time;
  path_changed(s);
}

void path_set_loop(PathEditorState& s, bool loop) {
  CameraPath& p = s.path;
  if (loop && !p.loop) {
    // Close the loop with one more mean key spacing.
    s.loop_gap = p.keys.size() > 1 ? key_span(p) / double(p.keys.size() - 1) : 1.0;
  }
  p.loop = loop;
  path_changed(s);
}

void path_replace(PathEditorState& s, CameraPath path) {
  s.path = std::move(path);
  if (s.path.loop) {
    const double gap = s.path.loop_duration - key_span(s.path);
    s.loop_gap = gap > 0 ? gap : 1.0;
  }
  s.selected = -1;
  s.t = 0;
  s.playing = false;
  path_changed(s);
}

CameraPath generate_camera_path(PathGenerator kind, int keys, double seconds, double elevation_deg,
                                const PathGenerateInputs& in) {
  if (kind == PathGenerator::kOrbit) {
    OrbitOptions o;
    o.centre = in.target;
    o.up = in.up.norm() > 0 ? Eigen::Vector3d(in.up.normalized()) : Eigen::Vector3d(0, 0, 1);
    const Eigen::Vector3d rel = in.eye - in.target;
    o.radius = rel.norm() > 1e-9 ? rel.norm() : 4.0;
    o.elevation_deg = elevation_deg;
    // Start where the view is: the azimuth of the eye in orbit_path's horizontal frame
    // (e1 = world x made horizontal, or y when up is x; e2 = up x e1).
    Eigen::Vector3d e1 = Eigen::Vector3d::UnitX() - o.up * o.up.x();
    if (e1.norm() < 1e-6) e1 = Eigen::Vector3d::UnitY() - o.up * o.up.y();
    e1.normalize();
    const Eigen::Vector3d e2 = o.up.cross(e1);
    o.start_azimuth_deg = std::atan2(rel.dot(e2), rel.dot(e1)) / kDeg;
    o.keys = std::max(2, keys);
    o.duration = seconds;
    o.fov_y = in.fov_y;
    return orbit_path(o);
  }
  if (!in.dataset || in.dataset->train.empty())
    throw Error("camera path: a spiral or a training-camera path needs a dataset with training cameras");
  std::vector<Pose> poses;
  std::vector<double> fovs;
  for (const View& v : in.dataset->train) {
    poses.push_back(v.c2w);
    fovs.push_back(2.0 * std::atan(0.5 * v.intrinsics.height / v.intrinsics.fy));
  }
  if (kind == PathGenerator::kSpiral) {
    SpiralOptions o;
    o.focus = in.dataset->aabb.center();
    o.duration = seconds;
    o.fov_y = fovs[0];
    o.keys_per_rotation = std::max(2, keys / o.rotations);
    return spiral_path(poses, o);
  }
  TrainPathOptions o;
  o.max_keys = std::max(0, keys);
  o.duration = seconds;
  o.fov_y = in.fov_y;
  return training_cameras_path(poses, fovs, o);
}

RenderJob make_render_job(const PathEditorState& s, const Eigen::Vector3f& background) {
  const PathRenderSettings& r = s.render;
  RenderJob job;
  job.path = s.path;
  job.width = r.width;
  job.height = r.height;
  job.fps = r.fps;
  job.path.width = r.width;
  job.path.height = r.height;
  job.path.fps = r.fps;
  job.spp = r.spp;
  job.out = r.out;
  job.background = background;
  // The viewer re-renders after edits: a changed path starts over, an unchanged one resumes.
  job.restart_if_different = true;
  if (is_video_path(r.out)) {
    job.modes = {FrameMode::kRgb};
  } else {
    job.modes.clear();
    const FrameMode all[4] = {FrameMode::kRgb, FrameMode::kDepth, FrameMode::kOpacity, FrameMode::kNormals};
    for (int m = 0; m < 4; ++m)
      if (r.modes[m]) job.modes.push_back(all[m]);
    if (job.modes.empty()) throw Error("render: choose at least one mode (rgb, depth, opacity, normals)");
    job.format = r.format == 1 ? FrameFileFormat::kExr : FrameFileFormat::kPng;
  }
  return job;
}

void add_path_geometry(GeometryBatch& b, PathEditorState& s, float scale) {
  const PathSpline* spline = path_spline(s);
  const int w = std::max(1, s.render.width), h = std::max(1, s.render.height);
  const float depth = 0.06f * scale;
  if (s.curve_version != s.version) {
    // Sampled once per edit, not per frame (constant speed inverts the arc length per sample).
    s.curve.clear();
    s.curve_version = s.version;
    if (spline && s.path.keys.size() > 1) {
      const int n = std::clamp(int(s.path.keys.size()) * 24, 64, 2400);
      const double t0 = spline->start_time(), d = spline->duration();
      for (int i = 0; i <= n; ++i) s.curve.push_back(spline->at(t0 + d * double(i) / n).c2w.col(3).cast<float>());
    }
  }
  // The curve, coloured from cyan at the start to magenta at the end.
  for (size_t i = 1; i < s.curve.size(); ++i) {
    const float f = float(i) / float(s.curve.size() - 1);
    b.line(s.curve[i - 1], s.curve[i], Eigen::Vector4f(0.2f + 0.8f * f, 0.95f - 0.7f * f, 1.0f, 0.95f));
  }
  for (int i = 0; i < int(s.path.keys.size()); ++i) {
    const CameraKey& k = s.path.keys[size_t(i)];
    CameraSample cam;
    cam.c2w = k.pose();
    cam.fov_y = k.fov_y;
    const bool sel = i == s.selected;
    const Eigen::Vector4f col =
        sel ? Eigen::Vector4f(1.0f, 0.9f, 0.15f, 1.0f) : Eigen::Vector4f(0.3f, 0.95f, 0.55f, 0.9f);
    b.frustum(cam.intrinsics(w, h), cam.c2w, sel ? 1.6f * depth : depth, col);
    if (sel) b.cross(k.position.cast<float>(), 0.4f * depth, col);
    b.points.push_back(
        {{float(k.position.x()), float(k.position.y()), float(k.position.z())}, {col[0], col[1], col[2], 1.0f}});
  }
  if (spline && !s.preview) {
    // The camera at the scrub position (when the view is not already looking through it).
    const CameraSample cam = spline->at(spline->start_time() + s.t);
    b.frustum(cam.intrinsics(w, h), cam.c2w, 1.3f * depth, Eigen::Vector4f(1.0f, 1.0f, 1.0f, 1.0f));
  }
}

}  // namespace pleno::ui
