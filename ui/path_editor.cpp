#include "ui/path_editor.h"

#include <imgui.h>
#include <imgui_stdlib.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <optional>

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

// ---- actions ----

namespace {

// Vertical field of view the controller shows (a snapped camera's own, else the free camera's).
double view_fov_y(const CameraController& c) {
  const CameraState& st = c.state();
  if (st.snapped_intrinsics && st.snapped_intrinsics->fy > 0)
    return 2.0 * std::atan(0.5 * st.snapped_intrinsics->height / st.snapped_intrinsics->fy);
  return st.fov_y;
}

}  // namespace

void apply_path_actions(PathEditorHost& host, const PathEditorActions& a) {
  PathEditorState& s = host.path_editor();
  const CameraController& camera = host.camera();
  auto note = [&](const std::string& m) {
    s.message = m;
    s.message_error = false;
  };
  const bool has_sel = s.selected >= 0 && s.selected < int(s.path.keys.size());
  const double fov = view_fov_y(camera);
  try {
    if (a.add_key) {
      const int i = path_insert_key(s, camera.pose(), fov, s.selected);
      note("added key " + std::to_string(i));
    }
    if (a.set_key_to_view && has_sel) {
      CameraKey& k = s.path.keys[size_t(s.selected)];
      k = CameraKey::from_pose(camera.pose(), fov, k.time);
      path_changed(s);
      note("key " + std::to_string(s.selected) + " set to the view");
    }
    if (a.delete_key && has_sel) path_delete_key(s, s.selected);
    if (a.move != 0 && has_sel) path_move_key(s, s.selected, a.move);
    if (a.go_to_key && s.selected >= 0 && s.selected < int(s.path.keys.size())) {
      const CameraKey& k = s.path.keys[size_t(s.selected)];
      CameraSample cam;
      cam.c2w = k.pose();
      cam.fov_y = k.fov_y;
      host.show_camera(cam.c2w, cam.intrinsics(s.render.width, s.render.height));
      s.preview = false;
      s.playing = false;
    }
    if (a.clear) path_replace(s, CameraPath{});
    if (a.generate) {
      PathGenerateInputs in;
      in.target = camera.state().target;
      in.eye = camera.pose().col(3);
      in.up = camera.state().world_up;
      in.fov_y = fov;
      in.dataset = host.dataset();
      path_replace(s, generate_camera_path(PathGenerator(s.generator), s.generate_keys, s.generate_seconds,
                                           s.orbit_elevation_deg, in));
      note("generated " + std::to_string(s.path.keys.size()) + " keys");
    }
    if (a.load) {
      CameraPath p = load_camera_path(s.file);
      if (p.width > 0 && p.height > 0) {
        s.render.width = p.width;
        s.render.height = p.height;
      }
      if (p.fps > 0) s.render.fps = float(p.fps);
      path_replace(s, std::move(p));
      note("loaded " + std::to_string(s.path.keys.size()) + " keys from " + s.file);
    }
    if (a.save) {
      CameraPath p = s.path;
      p.width = s.render.width;
      p.height = s.render.height;
      p.fps = s.render.fps;
      validate_camera_path(p, s.file);
      save_camera_path(s.file, p, CameraPathFormat(std::clamp(s.save_format, 0, 2)));
      note("saved " + std::to_string(p.keys.size()) + " keys to " + s.file);
    }
    if (a.scrubbed) preview_path_at(host, s.t);
    if (a.play) {
      s.playing = *a.play;
      const PathSpline* sp = path_spline(s);
      if (s.playing && sp && !s.path.loop && s.t >= sp->duration()) s.t = 0;
      if (s.playing) preview_path_at(host, s.t);
    }
    if (a.cancel) host.cancel_render();
    if (a.render || a.still) {
      if (!host.has_model()) throw Error("no trained model to render yet");
      if (host.render_status()->running) throw Error("a render is already running: cancel it first");
      const Eigen::Vector3f bg = host.background();
      bool started = false;
      if (a.render) {
        started = host.start_video(make_render_job(s, bg));
      } else {
        StillJob job;
        job.c2w = camera.pose();
        job.fov_y = fov;
        job.width = s.render.width;
        job.height = s.render.height;
        job.spp = s.render.spp;
        job.background = bg;
        job.out = s.render.still_out;
        started = host.start_still(std::move(job));
      }
      if (started && s.render.pause_training) host.pause_training_for_render();
      note(started ? (a.render ? "rendering " + s.render.out : "rendering a still to " + s.render.still_out)
                   : "a render is already running");
    }
  } catch (const std::exception& e) {
    s.message = e.what();
    s.message_error = true;
  }
}

void preview_path_at(PathEditorHost& host, double t) {
  PathEditorState& s = host.path_editor();
  const PathSpline* sp = path_spline(s);
  if (!sp) return;
  s.t = std::clamp(t, 0.0, sp->duration());
  const CameraSample cam = sp->at(sp->start_time() + s.t);
  // The preview shows the video's framing: its aspect and the path's field of view.
  host.show_camera(cam.c2w, cam.intrinsics(s.render.width, s.render.height));
  s.preview = true;
}

void advance_path_preview(PathEditorHost& host, double dt) {
  PathEditorState& s = host.path_editor();
  // Dragging or flying leaves the path's camera: the view is the user's again.
  if (s.preview && !host.camera().snapped()) {
    s.preview = false;
    s.playing = false;
  }
  if (!s.playing) return;
  const PathSpline* sp = path_spline(s);
  if (!sp || !(sp->duration() > 0)) {
    s.playing = false;
    return;
  }
  // Real time, but a slow UI frame does not skip more than a quarter second.
  double t = s.t + std::clamp(dt, 0.0, 0.25);
  if (t > sp->duration()) {
    if (s.path.loop) {
      t = std::fmod(t, sp->duration());
    } else {
      t = sp->duration();
      s.playing = false;
    }
  }
  preview_path_at(host, t);
}

// ---- script verbs ----

namespace {

using Result = ScriptHost::Result;

// Runs panel actions and reports the message they left when it is an error.
Result act(PathEditorHost& host, const PathEditorActions& pa) {
  PathEditorState& s = host.path_editor();
  s.message.clear();
  s.message_error = false;
  apply_path_actions(host, pa);
  if (s.message_error) return {true, s.message};
  if (!s.message.empty()) std::printf("pleno view: script: %s\n", s.message.c_str());
  return {};
}

// Actions with one flag set.
PathEditorActions only(bool PathEditorActions::*flag) {
  PathEditorActions pa;
  pa.*flag = true;
  return pa;
}

// The panel action `flag` as a verb.
template <bool PathEditorActions::*flag>
Result panel_action(PathEditorHost& host, const ScriptAction&, int) {
  return act(host, only(flag));
}

// A key index argument that names an existing key (else the error).
std::optional<int> key_index(PathEditorState& s, const ScriptAction& a) {
  const int i = int(a.num(0, 0));
  if (i < 0 || i >= int(s.path.keys.size())) return std::nullopt;
  return i;
}

// wait_render [T] and wait_render_frames N [T]: until the render ends (or has N frames).
Result wait_render(PathEditorHost& host, const ScriptAction& a, int frame, bool frames) {
  PathEditorState& s = host.path_editor();
  const double limit = a.num(frames ? 1 : 0, 120);
  if (frame == 0) s.script_wait_start = host.now_seconds();
  const auto st = host.render_status();
  if (!st->running) return {};
  if (frames && st->progress.done - st->progress.skipped >= int(a.num(0, 1))) return {};
  if (host.now_seconds() - s.script_wait_start > limit)
    return {true, "the render is still running after " + a.arg(frames ? 1 : 0) + " s"};
  return {false, ""};
}

const ScriptVerb<PathEditorHost> kPathVerbs[] = {
    {"path_clear", "", "removes every key", panel_action<&PathEditorActions::clear>},
    {"path_add_key", "", "appends the current view as a key",
     [](PathEditorHost& host, const ScriptAction&, int) {
       host.path_editor().selected = -1;
       return act(host, only(&PathEditorActions::add_key));
     }},
    {"path_select", "I", "selects key I; the view jumps to it",
     [](PathEditorHost& host, const ScriptAction& a, int) -> Result {
       PathEditorState& s = host.path_editor();
       const auto i = key_index(s, a);
       if (!i) return {true, "no key " + a.arg(0)};
       s.selected = *i;
       return act(host, only(&PathEditorActions::go_to_key));
     }},
    {"path_set_key", "", "the selected key takes the current view",
     panel_action<&PathEditorActions::set_key_to_view>},
    {"path_delete", "", "deletes the selected key", panel_action<&PathEditorActions::delete_key>},
    {"path_move", "up|down", "the selected key swaps cameras with the one before (up) or after it (times stay)",
     [](PathEditorHost& host, const ScriptAction& a, int) {
       PathEditorActions pa;
       pa.move = a.arg(0) == "up" ? -1 : +1;
       return act(host, pa);
     }},
    {"path_key_time", "T", "the selected key's time; a refused time shows why (see expect_path_error)",
     [](PathEditorHost& host, const ScriptAction& a, int) -> Result {
       // Like the panel's field: a refused time leaves the key and shows why.
       PathEditorState& s = host.path_editor();
       s.message.clear();
       s.message_error = false;
       try {
         path_set_key_time(s, s.selected, a.num(0, 0));
       } catch (const std::exception& e) {
         s.message = e.what();
         s.message_error = true;
       }
       return {};
     }},
    {"path_loop", "on|off", "closes the path into a loop, or opens it",
     [](PathEditorHost& host, const ScriptAction& a, int) -> Result {
       path_set_loop(host.path_editor(), a.flag(0));
       return {};
     }},
    {"path_constant_speed", "on|off", "the camera moves at a constant speed along the curve",
     [](PathEditorHost& host, const ScriptAction& a, int) -> Result {
       PathEditorState& s = host.path_editor();
       s.path.constant_speed = a.flag(0);
       path_changed(s);
       return {};
     }},
    {"path_generate", "orbit|spiral|train N [SECONDS]", "replaces the path with a generated one of N keys (36, 6 s)",
     [](PathEditorHost& host, const ScriptAction& a, int) -> Result {
       PathEditorState& s = host.path_editor();
       const std::string kind = a.arg(0);
       s.generator = kind == "spiral" ? 1 : kind == "train" ? 2 : 0;
       if (kind != "orbit" && kind != "spiral" && kind != "train") return {true, "expected orbit, spiral or train"};
       s.generate_keys = int(a.num(1, 36));
       s.generate_seconds = float(a.num(2, 6));
       return act(host, only(&PathEditorActions::generate));
     }},
    {"path_save", "FILE [pleno|nerfstudio|instant-ngp]", "saves the path (with the render's size and fps)",
     [](PathEditorHost& host, const ScriptAction& a, int) {
       PathEditorState& s = host.path_editor();
       s.file = host.resolve(a.arg(0));
       s.save_format = int(parse_camera_path_format(a.arg(1).empty() ? "pleno" : a.arg(1)));
       return act(host, only(&PathEditorActions::save));
     }},
    {"path_load", "FILE", "loads a path (Pleno, nerfstudio or instant-ngp)",
     [](PathEditorHost& host, const ScriptAction& a, int) {
       host.path_editor().file = host.resolve(a.arg(0));
       return act(host, only(&PathEditorActions::load));
     }},
    {"path_scrub", "T", "the view shows the path's camera at T seconds",
     [](PathEditorHost& host, const ScriptAction& a, int) {
       host.path_editor().t = a.num(0, 0);
       return act(host, only(&PathEditorActions::scrubbed));
     }},
    {"path_play", "on|off", "plays the path in the view, or stops",
     [](PathEditorHost& host, const ScriptAction& a, int) {
       PathEditorActions pa;
       pa.play = a.flag(0);
       return act(host, pa);
     }},
    {"path_render", "OUT W H FPS SPP [MODES] [png|exr]",
     "renders the path: an .mp4, or a folder of frames in MODES (e.g. rgb,depth; defaults 64 48 30 1)",
     [](PathEditorHost& host, const ScriptAction& a, int) {
       PathRenderSettings& r = host.path_editor().render;
       r.out = host.resolve(a.arg(0));
       r.width = int(a.num(1, 64));
       r.height = int(a.num(2, 48));
       r.fps = float(a.num(3, 30));
       r.spp = int(a.num(4, 1));
       if (!a.arg(5).empty()) {
         const std::vector<FrameMode> modes = parse_frame_modes(a.arg(5));
         for (bool& m : r.modes) m = false;
         for (FrameMode m : modes) r.modes[int(m)] = true;
       }
       r.format = a.arg(6) == "exr" ? 1 : 0;
       return act(host, only(&PathEditorActions::render));
     }},
    {"path_still", "OUT W H SPP", "renders the current view to one image (defaults 64 48 1)",
     [](PathEditorHost& host, const ScriptAction& a, int) {
       PathRenderSettings& r = host.path_editor().render;
       r.still_out = host.resolve(a.arg(0));
       r.width = int(a.num(1, 64));
       r.height = int(a.num(2, 48));
       r.spp = int(a.num(3, 1));
       return act(host, only(&PathEditorActions::still));
     }},
    {"path_cancel", "", "cancels the running render", panel_action<&PathEditorActions::cancel>},
    {"path_pause_training", "on|off", "whether a render pauses training while it runs",
     [](PathEditorHost& host, const ScriptAction& a, int) -> Result {
       host.path_editor().render.pause_training = a.flag(0);
       return {};
     }},
    {"wait_render", "[T]", "until the render has ended (fails after T seconds, default 120)",
     [](PathEditorHost& host, const ScriptAction& a, int frame) { return wait_render(host, a, frame, false); }},
    {"wait_render_frames", "N [T]", "until the render has rendered N frames or ended (fails after T s, 120)",
     [](PathEditorHost& host, const ScriptAction& a, int frame) { return wait_render(host, a, frame, true); }},
    {"expect_render", "ok|cancelled|error [TEXT]", "how the last render ended (an error mentioning TEXT)",
     [](PathEditorHost& host, const ScriptAction& a, int) -> Result {
       const auto st = host.render_status();
       const std::string want = a.arg(0);
       std::printf("pleno view: script: render %s: %d/%d frames in %.1f s (%.3f s per frame render), %s\n",
                   st->output.c_str(), st->progress.done, st->progress.total, st->result.seconds,
                   st->result.rendered > 0 ? st->result.render_seconds / st->result.rendered : 0.0,
                   st->running             ? "running"
                   : !st->error.empty()    ? ("error: " + st->error).c_str()
                   : st->cancelled         ? "cancelled"
                                           : "ok");
       if (st->running || !st->finished) return {true, "no finished render"};
       if (want == "error") {
         if (st->error.empty()) return {true, "the render did not fail"};
         if (!a.arg(1).empty() && st->error.find(a.arg(1)) == std::string::npos)
           return {true, "the error '" + st->error + "' does not mention '" + a.arg(1) + "'"};
         return {};
       }
       if (!st->error.empty()) return {true, "the render failed: " + st->error};
       if (want == "cancelled" && !st->cancelled) return {true, "the render was not cancelled"};
       if (want == "ok" && st->cancelled) return {true, "the render was cancelled"};
       return {};
     }},
    {"expect_path_keys", "N [loop|open]", "the path has N keys (and is a loop, or open)",
     [](PathEditorHost& host, const ScriptAction& a, int) -> Result {
       const CameraPath& p = host.path_editor().path;
       const int n = int(a.num(0, 0));
       if (int(p.keys.size()) != n)
         return {true, "the path has " + std::to_string(p.keys.size()) + " keys, expected " + a.arg(0)};
       if (a.arg(1) == "loop" && !p.loop) return {true, "the path is not a loop"};
       if (a.arg(1) == "open" && p.loop) return {true, "the path is a loop"};
       return {};
     }},
    {"expect_key", "I X Y Z T", "key I's position and time (within 1e-3)",
     [](PathEditorHost& host, const ScriptAction& a, int) -> Result {
       PathEditorState& s = host.path_editor();
       const auto i = key_index(s, a);
       if (!i) return {true, "no key " + a.arg(0)};
       const CameraKey& k = s.path.keys[size_t(*i)];
       const Eigen::Vector3d want(a.num(1, 0), a.num(2, 0), a.num(3, 0));
       if ((k.position - want).norm() > 1e-3 || std::abs(k.time - a.num(4, 0)) > 1e-3) {
         char buf[200];
         std::snprintf(buf, sizeof(buf), "key %d is at (%.4f, %.4f, %.4f), time %.4f", *i, k.position.x(),
                       k.position.y(), k.position.z(), k.time);
         return {true, buf};
       }
       return {};
     }},
    {"expect_playing", "", "the view follows the path's camera at a time past the start",
     [](PathEditorHost& host, const ScriptAction&, int) -> Result {
       PathEditorState& s = host.path_editor();
       const PathSpline* sp = path_spline(s);
       if (!sp || !s.playing || !s.preview) return {true, "the path is not playing in the view"};
       const Pose want = sp->at(sp->start_time() + s.t).c2w;
       std::printf("pleno view: script: playing at t = %.3f s\n", s.t);
       if (!(s.t > 0)) return {true, "the play position did not advance"};
       if ((host.camera().pose() - want).norm() > 1e-9) return {true, "the view is not the path's camera at t"};
       return {};
     }},
    {"expect_path_error", "TEXT", "the editor's last message is an error mentioning TEXT",
     [](PathEditorHost& host, const ScriptAction& a, int) -> Result {
       const PathEditorState& s = host.path_editor();
       if (!s.message_error) return {true, "the editor shows no error"};
       if (s.message.find(a.arg(0)) == std::string::npos)
         return {true, "the error '" + s.message + "' does not mention '" + a.arg(0) + "'"};
       std::printf("pleno view: script: editor error shown as expected: %s\n", s.message.c_str());
       return {};
     }},
};

}  // namespace

std::span<const ScriptVerb<PathEditorHost>> path_script_verbs() { return kPathVerbs; }

}  // namespace pleno::ui
