#include "ui/viewer.h"

#include <imgui.h>
#include <backends/imgui_impl_glfw.h>
#include <backends/imgui_impl_opengl3.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <mutex>
#include <optional>
#include <thread>

#include <sys/resource.h>

#include "core/data/import_transforms.h"
#include "core/nerf/evaluate.h"
#include "core/util/file_util.h"
#include "core/image/image_io.h"
#include "core/util/log.h"
#include "core/camera/rays.h"
#include "core/nerf/session.h"
#include "core/image/video_writer.h"
#include "ui/camera_controller.h"
#include "ui/colormap.h"
#include "ui/display_path.h"
#include "ui/frame_stats.h"
#include "ui/gl.h"
#include "ui/image_fit_panel.h"
#include "ui/image_fit_runner.h"
#include "ui/image_pass.h"
#include "ui/overlay.h"
#include "ui/panels.h"
#include "ui/path_editor.h"
#include "core/nerf/probes.h"
#include "ui/render_job_runner.h"
#include "ui/render_worker.h"
#include "ui/script.h"
#include "ui/thread_priority.h"
#include "ui/viewer_state.h"
#include "ui/viewer_impl.h"

namespace pleno::ui {

namespace {

// User + system CPU seconds of the whole process (every thread).
double process_cpu_seconds() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return double(u.ru_utime.tv_sec + u.ru_stime.tv_sec) + 1e-6 * double(u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}

// UI frame pacing (no vsync under Xvfb): full rate while the user interacts, a slow refresh
// (training progress) when idle, so the UI thread leaves the CPU to training and rendering; on
// software GL a redraw of the whole window costs tens of milliseconds.
constexpr double kUiFrameSeconds = 1.0 / 60.0;
constexpr double kUiIdleFrameSeconds = 1.0 / 12.0;
constexpr double kUiRenderingFrameSeconds = 1.0 / 2.0;
constexpr double kUiIdleAfter = 1.0;  // seconds without input before slowing down
constexpr float kViewRenderShare = 0.5f;       // CPU kept for rendering until the view has refined
constexpr double kProbeInterval = 0.5;         // seconds between live re-probes of a new model
constexpr const char* kFontPath = "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf";

Rect letterbox(const Rect& area, float aspect) {
  Rect r = area;
  if (area.w / std::max(1.0f, area.h) > aspect) {
    r.w = area.h * aspect;
    r.x = area.x + 0.5f * (area.w - r.w);
  } else {
    r.h = area.w / aspect;
    r.y = area.y + 0.5f * (area.h - r.h);
  }
  return r;
}

bool has_extension(const std::string& path, const char* ext) {
  const std::string e = std::filesystem::path(path).extension().string();
  std::string lower;
  for (char c : e) lower += char(std::tolower(static_cast<unsigned char>(c)));
  return lower == ext;
}

}  // namespace

void Viewer::init() {
  const ViewerOptions& opts = m_opts;
  if (!glfwInit()) throw ViewerUnavailable("cannot initialise GLFW (no display?)");
  glfwWindowHint(GLFW_CONTEXT_VERSION_MAJOR, 3);
  glfwWindowHint(GLFW_CONTEXT_VERSION_MINOR, 3);
  glfwWindowHint(GLFW_OPENGL_PROFILE, GLFW_OPENGL_CORE_PROFILE);
  glfwWindowHint(GLFW_OPENGL_FORWARD_COMPAT, GLFW_TRUE);
  m_glfw_ready = true;
  m_window = glfwCreateWindow(std::max(640, opts.width), std::max(480, opts.height), "Pleno", nullptr, nullptr);
  if (!m_window) {
    throw ViewerUnavailable("cannot create an OpenGL 3.3 core window");
  }
  glfwMakeContextCurrent(m_window);
  glfwSwapInterval(1);
  glfwSetWindowUserPointer(m_window, this);
  glfwSetDropCallback(m_window, &Viewer::drop_callback);

  IMGUI_CHECKVERSION();
  ImGui::CreateContext();
  ImGuiIO& io = ImGui::GetIO();
  io.IniFilename = nullptr;  // layout is computed, not saved
  if (std::filesystem::exists(kFontPath)) io.Fonts->AddFontFromFileTTF(kFontPath, 15.0f);
  ImGui::StyleColorsDark();
  ImGuiStyle& style = ImGui::GetStyle();
  style.WindowRounding = 0;
  style.FrameRounding = 3;
  style.GrabRounding = 3;
  style.WindowBorderSize = 0;
  style.Colors[ImGuiCol_WindowBg] = ImVec4(0.10f, 0.11f, 0.13f, 0.97f);
  ImGui_ImplGlfw_InitForOpenGL(m_window, true);
  ImGui_ImplOpenGL3_Init("#version 330 core");
  m_imgui_ready = true;
  m_gl = std::make_unique<GlResources>();
  m_baked = std::make_unique<BakedRenderer>();

  m_session.set_publish_interval(0.5);
  m_session.set_eval(m_train_panel.eval_seconds, m_train_panel.eval_views);
  // The fields hold what they load; inside the working folder, relative to it (the same file).
  m_train_panel.dataset_path = relative_to_working_dir(opts.data);
  if (opts.baked) {
    // A baked scene on its own: nothing for the session to load.
    set_baked(opts.baked, true);
  } else if (has_extension(opts.data, ".pleno")) {
    m_train_panel.snapshot_path = relative_to_working_dir(opts.data);
    m_session.load_snapshot(opts.data, "");
  } else {
    m_session.load_dataset(opts.data, dataset_options());
    if (opts.train) m_session.set_training(true);
  }
  if (!opts.script.empty()) {
    m_script.emplace(parse_script(read_file_text(opts.script), opts.script), opts.script);
    m_script_start = now_seconds();
  }
}

Viewer::~Viewer() {
  m_fit.reset();
  m_baked.reset();
  m_gl.reset();
  if (m_imgui_ready) {
    ImGui_ImplOpenGL3_Shutdown();
    ImGui_ImplGlfw_Shutdown();
    ImGui::DestroyContext();
  }
  if (m_window) glfwDestroyWindow(m_window);
  if (m_glfw_ready) glfwTerminate();
}

void Viewer::drop_callback(GLFWwindow* window, int count, const char** paths) {
  auto* v = static_cast<Viewer*>(glfwGetWindowUserPointer(window));
  for (int i = 0; i < count && v; ++i) v->m_dropped.emplace_back(paths[i]);
}

std::string Viewer::resolve(const std::string& path) const {
  if (path.empty() || std::filesystem::path(path).is_absolute()) return path;
  return (std::filesystem::path(m_opts.screenshot_dir) / path).string();
}

int Viewer::run() {
  m_last_time = now_seconds();
  const bool bench = m_opts.bench_seconds > 0;
  if (bench) {
    if (!m_baked || !m_baked->ready()) throw Error("pleno view --bench: needs a baked scene (a .glb from pleno bake)");
    glfwSwapInterval(0);
    m_bench_start = now_seconds();
    m_bench_cpu_start = process_cpu_seconds();
  }
  while (!glfwWindowShouldClose(m_window) && !m_quit) {
    if (bench) {
      // Whole frames back to back: UI, draw, swap and the GL work finished (llvmpipe rasterises
      // in the swap and glFinish).
      // The first 5 frames upload the textures and compile the shaders: not
      // timed, and the measured seconds start after them.
      const double start = now_seconds();
      if (m_bench_warmup > 0) {
        bench_orbit(0);
        frame();
        glfwSwapBuffers(m_window);
        glFinish();
        if (--m_bench_warmup == 0) {
          m_bench_start = now_seconds();
          m_bench_cpu_start = process_cpu_seconds();
        }
        continue;
      }
      if (start - m_bench_start >= m_opts.bench_seconds) break;
      bench_orbit(start - m_bench_start);
      frame();
      glfwSwapBuffers(m_window);
      glFinish();
      m_bench_frames.push_back(now_seconds() - start);
      m_bench_cpu.push_back(process_cpu_seconds());
      continue;
    }
    const double start = now_seconds();
    if (start - m_last_priority_check > 2.0) {
      lower_worker_priorities();
      m_last_priority_check = start;
    }
    if (m_last_frame_start > 0) m_frame_times.add(start - m_last_frame_start);
    m_last_frame_start = start;
    frame();
    glfwSwapBuffers(m_window);  // llvmpipe rasterises here: part of the frame's work
    m_frame_work.add(now_seconds() - start);
    // While a video renders and nobody interacts, a few UI frames a second show its progress; on
    // software GL each frame costs a core for tens of milliseconds that the render can use.
    const double idle = m_render_job.running() ? kUiRenderingFrameSeconds : kUiIdleFrameSeconds;
    const double budget = start - m_last_input < kUiIdleAfter ? kUiFrameSeconds : idle;
    const double left = budget - (now_seconds() - start);
    if (left > 0) std::this_thread::sleep_for(std::chrono::duration<double>(left));
  }
  int code = 0;
  if (bench) finish_bench();
  if (m_script) {
    if (!m_script->finished()) std::fprintf(stderr, "pleno view: script ended early (window closed)\n");
    code = m_script->failures().empty() ? 0 : 1;
  }
  m_session.set_training(false);
  return code;
}

void Viewer::apply_injected_input() {
  if (!m_script) return;
  ImGuiIO& io = ImGui::GetIO();
  // A scripted session owns the pointer and keys (there is nobody at the keyboard).
  io.MousePos = m_inject.mouse;
  for (int b = 0; b < 3; ++b) io.MouseDown[b] = m_inject.buttons[b];
  io.MouseWheel += m_inject.wheel;
  m_inject.wheel = 0;
  for (int k = 0; k < 512; ++k) io.KeysDown[k] = m_inject.keys[k];
  io.KeyShift = m_inject.keys[GLFW_KEY_LEFT_SHIFT];
}

void Viewer::frame() {
  const double t = now_seconds();
  const double dt = t - m_last_time;
  m_last_time = t;
  glfwPollEvents();
  // The session's state before the script runs: a wait that sees a step and a check after it
  // in the same tick read one snapshot (checked one frame late, an error published before that
  // step could be missing).
  m_state = m_session.state();
  on_state_change();
  poll_bake();
  if (m_script) {
    m_script->tick(*this, t);
    if (t - m_script_start > m_script_watchdog) {
      std::fprintf(stderr, "pleno view: script watchdog: still running after %.0f s, quitting\n", m_script_watchdog);
      m_script->fail(ScriptAction{0, "watchdog", {}}, "timeout");
      m_quit = true;
    }
    if (m_script->finished()) m_quit = true;
  }
  for (const std::string& p : m_dropped) {
    if (should_import(p)) {  // photos or a video: import them, then train (ui/import_runner.h)
      m_import_panel.open = true;
      m_import_panel.input = p;
      m_import_panel.out_dir.clear();
      if (!m_import.start(import_options_from_panel(m_import_panel)))
        log_warn("an import is already running; dropped " + p + " ignored");
    } else if (has_extension(p, ".pleno")) {
      m_train_panel.snapshot_path = relative_to_working_dir(p);
      m_session.load_snapshot(p, "");
    } else {
      m_train_panel.dataset_path = relative_to_working_dir(p);
      m_train_panel.options_loaded = false;
      m_session.load_dataset(p, dataset_options());
    }
  }
  m_dropped.clear();
  if (const auto imp = m_import.status(); imp->running && imp->scene) {
    if (imp->serial != m_import_live_serial) m_import_live_serial = imp->serial, m_import_live_cameras = 0;
    m_import_live_cameras = std::max(m_import_live_cameras, imp->scene->cameras.size());
    if (imp->serial != m_import_framed) {
      // The import's first model: home on its normalised world (cameras about
      // kCaptureCameraRadius around the origin, up +Z), far enough that every camera is in view.
      m_import_framed = imp->serial;
      double r = kCaptureCameraRadius;
      for (const Pose& c : imp->scene->cameras) r = std::max(r, c.col(3).norm());
      m_camera.set_home(Eigen::Vector3d::Zero(), 1.15 * r / std::sin(0.5 * m_camera.state().fov_y),
                        Eigen::Vector3d(0, 0, 1));
      m_camera_moved = true;
    }
  }
  if (const auto imp = m_import.status(); imp->finished && imp->serial != m_import_seen) {
    m_import_seen = imp->serial;
    if (imp->error.empty() && !imp->cancelled) {
      m_train_panel.dataset_path = relative_to_working_dir(imp->out_dir);
      m_train_panel.options_loaded = false;
      m_session.load_dataset(imp->out_dir, dataset_options());
      m_session.set_training(true);
    }
  }

  ImGui_ImplOpenGL3_NewFrame();
  ImGui_ImplGlfw_NewFrame();
  apply_injected_input();
  ImGui::NewFrame();

  int win_w = 0, win_h = 0;
  glfwGetWindowSize(m_window, &win_w, &win_h);
  const bool bench = m_opts.bench_seconds > 0;  // the viewport fills the window, no panels
  const float left_w = bench ? 0.0f : std::clamp(win_w * 0.26f, 300.0f, 400.0f);
  const bool right_on = m_inspect.has_ray || m_inspect.slice_on;
  const float right_w = right_on ? std::clamp(win_w * 0.22f, 260.0f, 360.0f) : 0.0f;
  const Rect left{0, 0, left_w, float(win_h)};
  const Rect right{float(win_w) - right_w, 0, right_w, float(win_h)};
  const Rect viewport{left_w, 0, std::max(1.0f, float(win_w) - left_w - right_w), float(win_h)};

  UiActions act;
  if (!bench) draw_panels(left, right, act);
  viewport_interaction(viewport, act);
  handle_shortcuts(act);

  CameraInput in;
  in.dt = dt;
  in.viewport_height = viewport.h;
  const ImGuiIO& io = ImGui::GetIO();
  if (m_camera.state().fly && !io.WantTextInput) {
    in.forward = ImGui::IsKeyDown(GLFW_KEY_W);
    in.back = ImGui::IsKeyDown(GLFW_KEY_S);
    in.left = ImGui::IsKeyDown(GLFW_KEY_A);
    in.right = ImGui::IsKeyDown(GLFW_KEY_D);
    in.down = ImGui::IsKeyDown(GLFW_KEY_Q);
    in.up = ImGui::IsKeyDown(GLFW_KEY_E);
    in.fast = io.KeyShift;
  }
  // Mouse parts of the input were filled by viewport_interaction through m_camera directly.
  m_camera_moved |= m_camera.update(in);
  apply_actions(act);
  update_path(dt);
  if (m_snap.index >= 0 && !m_camera.snapped()) {
    // The user moved away from the dataset view.
    m_snap.index = -1;
    m_gl->image.set_truth(nullptr);
  }

  {
    const ImGuiIO& io2 = ImGui::GetIO();
    bool input = m_camera_moved || io2.MouseDelta.x != 0 || io2.MouseDelta.y != 0 || io2.MouseWheel != 0 ||
                 ImGui::IsAnyMouseDown() || io2.WantTextInput;
    for (int k = 0; k < 512 && !input; ++k) input = io2.KeysDown[k];
    if (input) m_last_input = t;
  }
  update_render_request(viewport);
  m_camera_moved = false;
  poll_frame();
  update_probes();
  draw_viewport_hud(viewport);

  ImGui::Render();
  int fb_w = 0, fb_h = 0;
  glfwGetFramebufferSize(m_window, &fb_w, &fb_h);
  glViewport(0, 0, fb_w, fb_h);
  glClearColor(0.06f, 0.065f, 0.075f, 1.0f);
  glClearDepth(1.0);
  if (baked_mode() && m_baked && m_baked->ready()) {
    // draw_scene clears the viewport with the scene's background (colour and depth): clear only
    // the strips beside it here, so that every pixel is cleared once a frame (a full-window
    // clear costs llvmpipe a pass over the framebuffer; with --bench there is no strip at all).
    const float sx = float(fb_w) / float(std::max(1, win_w));
    const int x0 = int(std::lround(viewport.x * sx)), x1 = int(std::lround((viewport.x + viewport.w) * sx));
    glEnable(GL_SCISSOR_TEST);
    if (x0 > 0) {
      glScissor(0, 0, x0, fb_h);
      glClear(GL_COLOR_BUFFER_BIT);
    }
    if (x1 < fb_w) {
      glScissor(x1, 0, fb_w - x1, fb_h);
      glClear(GL_COLOR_BUFFER_BIT);
    }
    glDisable(GL_SCISSOR_TEST);
  } else {
    glClear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT);
  }
  draw_scene(viewport);
  glViewport(0, 0, fb_w, fb_h);
  ImGui_ImplOpenGL3_RenderDrawData(ImGui::GetDrawData());
  take_screenshots();
}

void Viewer::on_state_change() {
  if (!m_state) return;
  if (m_state->dataset && m_state->dataset != m_dataset) {
    m_dataset = m_state->dataset;
    on_new_dataset(*m_dataset);
  }
  if (m_state->model && (m_view.follow_training || !m_model) && m_state->model != m_model) {
    m_model = m_state->model;
    m_model_version = m_state->model_version;
  }
}

void Viewer::load_dataset_points(const Dataset& data) {
  m_dataset_points.clear();
  m_points_error.clear();
  const std::string ply = dataset_point_cloud_path(data.source);
  if (ply.empty()) return;
  try {
    std::vector<Eigen::Vector3d> xyz;
    std::vector<std::array<uint8_t, 3>> rgb;
    read_point_cloud_ply(ply, &xyz, &rgb);
    m_dataset_points.reserve(xyz.size());
    for (size_t i = 0; i < xyz.size(); ++i)
      m_dataset_points.push_back({{float(xyz[i].x()), float(xyz[i].y()), float(xyz[i].z())},
                                  {rgb[i][0] / 255.0f, rgb[i][1] / 255.0f, rgb[i][2] / 255.0f, 1.0f}});
  } catch (const std::exception& e) {
    // A missing or corrupt PLY costs only the points: the dataset trains on.
    m_points_error = e.what();
    log_warn("point cloud not shown: " + m_points_error);
  }
}

// While an import runs: its latest model's cameras (frustums) and sparse points, in the import's
// normalised world (cameras about kCaptureCameraRadius from the origin, up +Z).
void Viewer::add_import_geometry(GeometryBatch& b) {
  const auto st = m_import.status();
  if (!st->running || !st->scene) return;
  const ImportedScene& s = *st->scene;
  if (m_view.show_cameras)
    for (size_t i = 0; i < s.cameras.size() && i < s.intrinsics.size(); ++i)
      b.frustum(s.intrinsics[i], s.cameras[i], 0.35f, Eigen::Vector4f(0.3f, 1.0f, 0.45f, 0.85f));
  if (m_view.show_points)
    for (size_t i = 0; i < s.points.size() && i < s.colours.size(); ++i)
      b.points.push_back({{float(s.points[i].x()), float(s.points[i].y()), float(s.points[i].z())},
                          {s.colours[i][0] / 255.0f, s.colours[i][1] / 255.0f, s.colours[i][2] / 255.0f, 1.0f}});
}

void Viewer::on_new_dataset(const Dataset& data) {
  load_dataset_points(data);
  // Home: the scene centre seen from the train cameras' median distance; world up from the
  // cameras' mean up vector, snapped to an axis when close to one.
  const Eigen::Vector3d centre = data.aabb.center();
  std::vector<double> dist;
  Eigen::Vector3d up(0, 0, 0);
  for (const View& v : data.train) {
    dist.push_back((v.c2w.col(3) - centre).norm());
    up += v.c2w.col(1);
  }
  double d = data.aabb.sizes().norm() * 1.2;
  if (!dist.empty()) {
    std::nth_element(dist.begin(), dist.begin() + dist.size() / 2, dist.end());
    d = dist[dist.size() / 2];
  }
  up = up.norm() > 1e-6 ? Eigen::Vector3d(up.normalized()) : Eigen::Vector3d(0, 0, 1);
  for (int a = 0; a < 3; ++a)
    if (std::abs(up[a]) > 0.8) up = Eigen::Vector3d::Unit(a) * (up[a] > 0 ? 1.0 : -1.0);
  double fov = m_camera.state().fov_y;
  if (!data.train.empty() && data.train[0].intrinsics.fy > 0)
    fov = 2 * std::atan(0.5 * data.train[0].intrinsics.height / data.train[0].intrinsics.fy);
  // Far enough that the content's sphere (half the box's side, the inner region for
  // aabb_scale > 1) fits the vertical field of view: the dataset cameras' median distance alone
  // put lego's model partly outside the window.
  const double content = 0.5 * data.aabb.sizes().maxCoeff() / std::max(1.0, data.aabb_scale);
  d = std::max(d, 1.15 * content / std::sin(0.5 * fov));
  m_camera.set_home(centre, d, up);
  if (!data.train.empty() && data.train[0].intrinsics.fy > 0) m_camera.set_fov(fov);
  m_snap = SnapState{};
  m_gl->image.set_truth(nullptr);
  m_inspect.has_ray = false;
  m_inspect.profile = RayProfile{};
  m_inspect.lobe = RadianceLobe{};
  m_train_panel.dataset_path = relative_to_working_dir(data.source);
  m_train_panel.options_loaded = false;
  m_camera_moved = true;
}

void Viewer::snap(int split, int index) {
  if (!m_dataset) return;
  const auto& views = split == 0 ? m_dataset->train : m_dataset->test;
  if (views.empty()) return;
  index = ((index % int(views.size())) + int(views.size())) % int(views.size());
  m_snap = SnapState{split, index};
  m_path.preview = false;
  m_path.playing = false;
  const View& v = views[index];
  m_camera.snap_to(v.c2w, v.intrinsics);
  const ImageF truth = ground_truth_rgb(v, m_dataset->background);
  m_gl->image.set_truth(&truth);
  m_camera_moved = true;
}

void Viewer::draw_panels(const Rect& left, const Rect& right, UiActions& act) {
  const ImGuiWindowFlags fixed = ImGuiWindowFlags_NoMove | ImGuiWindowFlags_NoResize | ImGuiWindowFlags_NoCollapse |
                                 ImGuiWindowFlags_NoSavedSettings | ImGuiWindowFlags_NoBringToFrontOnFocus;
  ImGui::SetNextWindowPos(ImVec2(left.x, left.y));
  ImGui::SetNextWindowSize(ImVec2(left.w, left.h));
  ImGui::Begin("Pleno", nullptr, fixed);
  ImGui::PushItemWidth(-130);  // room for the labels right of the widgets
  if (m_state) {
    if (ImGui::CollapsingHeader("Training", ImGuiTreeNodeFlags_DefaultOpen))
      draw_training_panel(m_train_panel, *m_state, act);
  }
  if (ImGui::CollapsingHeader("View", ImGuiTreeNodeFlags_DefaultOpen)) {
    ViewPanelInfo info;
    info.dataset = m_dataset.get();
    info.snap = m_snap;
    info.fly = m_camera.state().fly;
    info.fov_y = m_camera.state().fov_y;
    info.fly_speed = m_camera.state().fly_speed;
    info.render = m_worker.stats();
    info.frame = m_frame.get();
    info.frame_times = &m_frame_times;
    info.frame_work = &m_frame_work;
    info.last_screenshot = m_last_screenshot;
    info.points = m_dataset_points.size();
    info.points_error = m_points_error;
    draw_view_panel(m_view, info, act);
    ImGui::Checkbox("large curves window [C]", &m_show_curves_window);
    ImGui::Checkbox("image fitting (2D exercise)", &m_fit_panel.open);
    ImGui::Checkbox("camera path and video [K]", &m_path_window);
    ImGui::Checkbox("import photos or video", &m_import_panel.open);
  }
  if (ImGui::CollapsingHeader("Bake for fly-through")) {
    const auto st = m_bake.status();
    BakePanelInfo info;
    info.status = st.get();
    info.has_model = m_model != nullptr;
    info.has_baked = m_baked && m_baked->ready();
    info.baked_triangles = info.has_baked ? (long long)m_baked->triangles() : 0;
    info.baked_degree = info.has_baked ? m_baked->degree() : 0;
    BakePanelActions ba;
    draw_bake_panel(m_bake_panel, info, ba);
    if (ba.start) start_bake();
    if (ba.cancel) m_bake.cancel();
  }
  ImGui::PopItemWidth();
  ImGui::End();

  if (right.w > 0) {
    ImGui::SetNextWindowPos(ImVec2(right.x, right.y));
    ImGui::SetNextWindowSize(ImVec2(right.w, right.h));
    ImGui::Begin("Inspector", nullptr, fixed);
    draw_inspector_panel(m_inspect, (ImTextureID)(intptr_t)m_gl->lobe.id(), (ImTextureID)(intptr_t)m_gl->slice.id(), act);
    ImGui::End();
  }
  if (m_fit_panel.open) draw_image_fit();
  if (m_path_window) {
    // Beside the right edge of the viewport, clear of the inspector column.
    ImGui::SetNextWindowPos(ImVec2(std::max(left.w + 10, right.x - 450), 8), ImGuiCond_Appearing);
    ImGui::SetNextWindowSize(ImVec2(440, std::min(790.0f, left.h - 16)), ImGuiCond_Appearing);
    ImGui::SetNextWindowBgAlpha(0.92f);
    if (ImGui::Begin("Camera path and video", &m_path_window, ImGuiWindowFlags_NoSavedSettings)) {
      PathEditorInfo info;
      const auto job = m_render_job.status();
      info.job = job.get();
      info.has_model = m_model != nullptr;
      info.has_dataset = m_dataset && !m_dataset->train.empty();
      PathEditorActions pa;
      ImGui::PushItemWidth(-150);
      draw_path_editor_panel(m_path, info, pa);
      ImGui::PopItemWidth();
      apply_path_actions(*this, pa);
    }
    ImGui::End();
  }
  if (m_import_panel.open) {
    ImGui::SetNextWindowPos(ImVec2(left.w + 20, 40), ImGuiCond_Appearing);
    ImGui::SetNextWindowSize(ImVec2(460, 360), ImGuiCond_Appearing);
    ImGui::SetNextWindowBgAlpha(0.92f);
    if (ImGui::Begin("Import photos or video", &m_import_panel.open, ImGuiWindowFlags_NoSavedSettings)) {
      ImportPanelActions ia;
      draw_import_panel(m_import_panel, *m_import.status(), ia);
      if (ia.start) m_import.start(import_options_from_panel(m_import_panel));
      if (ia.cancel) m_import.cancel();
    }
    ImGui::End();
  }
  if (m_show_curves_window && m_state) {
    ImGui::SetNextWindowPos(ImVec2(left.w + 20, 70), ImGuiCond_Appearing);
    ImGui::SetNextWindowSize(ImVec2(560, 470), ImGuiCond_Appearing);
    ImGui::SetNextWindowBgAlpha(0.92f);
    if (ImGui::Begin("Training curves", &m_show_curves_window, ImGuiWindowFlags_NoSavedSettings)) {
      ImGui::Checkbox("x axis: steps", &m_train_panel.x_axis_steps);
      ImGui::SameLine();
      ImGui::Text("  step %lld, %.1f s, %.2f M samples/s, %.1f samples/ray", (long long)m_state->step,
                  m_state->train_seconds, m_state->samples_per_second * 1e-6, m_state->samples_per_ray);
      draw_training_curves(m_train_panel, *m_state, 190);
    }
    ImGui::End();
  }
}

void Viewer::draw_image_fit() {
  if (!m_fit) m_fit = std::make_unique<ImageFitRunner>();
  const auto snap = m_fit->snapshot();
  auto upload = [](Texture& tex, const ImageF& img) {
    std::vector<uint8_t> px(img.pixel_count() * 4, 255);
    for (size_t i = 0; i < img.pixel_count(); ++i)
      for (int c = 0; c < 3; ++c)
        px[i * 4 + c] = uint8_t(std::lround(std::clamp(img.data[i * img.channels + std::min(c, img.channels - 1)], 0.0f, 1.0f) * 255));
    tex.upload_rgba8(img.width, img.height, px.data(), false);
  };
  if (snap->target && snap->target.get() != m_fit_target_uploaded) {
    upload(m_gl->fit_target, *snap->target);
    m_fit_target_uploaded = snap->target.get();
  }
  if (snap->reconstruction && snap->reconstruction.get() != m_fit_recon_uploaded) {
    upload(m_gl->fit_reconstruction, *snap->reconstruction);
    m_fit_recon_uploaded = snap->reconstruction.get();
  }
  ImGui::SetNextWindowPos(ImVec2(420, 60), ImGuiCond_Appearing);
  ImageFitActions act;
  draw_image_fit_window(m_fit_panel, *snap, (ImTextureID)(intptr_t)m_gl->fit_target.id(),
                        (ImTextureID)(intptr_t)m_gl->fit_reconstruction.id(), act);
  if (!m_fit_error.empty() && m_fit_panel.open) {
    ImGui::Begin("Image fitting (2D exercise)");
    ImGui::TextColored(ImVec4(1.0f, 0.42f, 0.38f, 1.0f), "error: %s", m_fit_error.c_str());
    ImGui::End();
  }
  if (act.set_running) m_fit->set_running(*act.set_running);
  if (act.start) {
    m_fit_error.clear();
    // The target: the named image, or the first training view on the dataset background.
    try {
      ImageF target;
      if (!m_fit_panel.image_path.empty()) {
        float scale = 1;
        target = rgb_target_for_fit(read_image(m_fit_panel.image_path), &scale);
      } else if (m_dataset && !m_dataset->train.empty()) {
        target = ground_truth_rgb(m_dataset->train[0], m_dataset->background);
      } else {
        throw Error("no image: type a path or load a dataset");
      }
      const std::string label = act.start->encoding == FitEncoding::kNone
                                    ? std::string("no PE")
                                    : "PE L=" + std::to_string(act.start->pe_octaves);
      m_fit->start(target, *act.start, label);
    } catch (const std::exception& e) {
      m_fit_error = e.what();  // shown in the window
    }
  }
}

void Viewer::viewport_interaction(const Rect& vp, UiActions& act) {
  // An invisible full-viewport ImGui window owns the mouse there, so panels and the viewport
  // never both react to one click.
  ImGui::SetNextWindowPos(ImVec2(vp.x, vp.y));
  ImGui::SetNextWindowSize(ImVec2(vp.w, vp.h));
  ImGui::PushStyleVar(ImGuiStyleVar_WindowPadding, ImVec2(0, 0));
  ImGui::Begin("##viewport", nullptr,
               ImGuiWindowFlags_NoDecoration | ImGuiWindowFlags_NoBackground | ImGuiWindowFlags_NoMove |
                   ImGuiWindowFlags_NoSavedSettings | ImGuiWindowFlags_NoBringToFrontOnFocus |
                   ImGuiWindowFlags_NoScrollWithMouse);
  ImGui::InvisibleButton("view", ImVec2(vp.w, vp.h),
                         ImGuiButtonFlags_MouseButtonLeft | ImGuiButtonFlags_MouseButtonRight |
                             ImGuiButtonFlags_MouseButtonMiddle);
  const bool hovered = ImGui::IsItemHovered();
  const bool active = ImGui::IsItemActive();
  const ImGuiIO& io = ImGui::GetIO();
  if (ImGui::IsItemActivated()) {
    m_press_pos = io.MousePos;
    m_pressing = true;
  }
  CameraInput in;
  in.hovered = hovered;
  in.viewport_height = vp.h;
  if (active) {
    in.mouse_delta = Eigen::Vector2f(io.MouseDelta.x, io.MouseDelta.y);
    if (!std::isfinite(in.mouse_delta.x()) || !std::isfinite(in.mouse_delta.y())) in.mouse_delta.setZero();
    const bool shift = io.KeyShift;
    in.drag_rotate = io.MouseDown[0] && !shift;
    in.drag_pan = io.MouseDown[1] || io.MouseDown[2] || (io.MouseDown[0] && shift);
  }
  if (hovered) in.wheel = io.MouseWheel;
  m_camera_moved |= m_camera.update(in);
  if (m_pressing && ImGui::IsMouseReleased(ImGuiMouseButton_Left)) {
    m_pressing = false;
    const float dx = io.MousePos.x - m_press_pos.x, dy = io.MousePos.y - m_press_pos.y;
    if (dx * dx + dy * dy < 16.0f) inspect_pixel(m_press_pos.x, m_press_pos.y);
  }
  if (!io.MouseDown[0] && !io.MouseDown[1] && !io.MouseDown[2]) m_pressing = false;
  ImGui::End();
  ImGui::PopStyleVar();
  (void)act;
}

void Viewer::handle_shortcuts(UiActions& act) {
  const ImGuiIO& io = ImGui::GetIO();
  if (io.WantTextInput) return;
  auto pressed = [](int key) { return ImGui::IsKeyPressed(key, false); };
  for (int i = 0; i < kRenderModeCount; ++i)
    if (pressed(GLFW_KEY_1 + i)) m_view.mode = RenderMode(i);
  if (pressed(GLFW_KEY_F)) act.fly = !m_camera.state().fly;
  if (pressed(GLFW_KEY_R)) act.reset_camera = true;
  if (pressed(GLFW_KEY_LEFT_BRACKET) || pressed(GLFW_KEY_PAGE_UP)) act.snap_delta = -1;
  if (pressed(GLFW_KEY_RIGHT_BRACKET) || pressed(GLFW_KEY_PAGE_DOWN)) act.snap_delta = +1;
  if (pressed(GLFW_KEY_T)) act.snap_split = 1 - m_snap.split;
  if (pressed(GLFW_KEY_G)) m_view.truth = TruthDisplay((int(m_view.truth) + 1) % 3);
  if (pressed(GLFW_KEY_SPACE) && m_state) act.set_training = !m_state->training;
  if (pressed(GLFW_KEY_P)) act.screenshot = true;
  if (pressed(GLFW_KEY_C)) m_show_curves_window = !m_show_curves_window;
  if (pressed(GLFW_KEY_K)) m_path_window = !m_path_window;
  if (pressed(GLFW_KEY_O)) m_inspect.slice_on = !m_inspect.slice_on;
  if (pressed(GLFW_KEY_ESCAPE)) {
    if (m_snap.index >= 0) act.unsnap = true;
    else act.clear_inspection = true;
  }
}

void Viewer::apply_actions(const UiActions& act) {
  if (act.load_dataset) m_session.load_dataset(*act.load_dataset, dataset_options());
  if (act.load_snapshot) m_session.load_snapshot(*act.load_snapshot, "");
  if (act.save_snapshot) m_session.save_snapshot(*act.save_snapshot);
  if (act.set_training) m_session.set_training(*act.set_training);
  if (act.step) m_session.step_once();
  if (act.reset) m_session.reset();
  if (act.apply_options) m_session.set_options(*act.apply_options);
  if (act.set_eval) m_session.set_eval(act.set_eval->first, act.set_eval->second);
  if (act.reset_camera) {
    m_camera.reset();
    m_camera_moved = true;
  }
  if (act.fly) m_camera.set_fly(*act.fly);
  if (act.fov) {
    m_camera.set_fov(*act.fov);
    m_camera_moved = true;
  }
  if (act.snap_split) snap(*act.snap_split, m_snap.index >= 0 ? m_snap.index : 0);
  if (act.snap_delta != 0) snap(m_snap.split, m_snap.index < 0 ? (act.snap_delta > 0 ? 0 : -1) : m_snap.index + act.snap_delta);
  if (act.unsnap && m_snap.index >= 0) {
    m_camera.unsnap();
    m_camera_moved = true;
  }
  if (act.clear_inspection) {
    m_inspect.has_ray = false;
    m_inspect.profile = RayProfile{};
    m_inspect.lobe = RadianceLobe{};
  }
  if (act.screenshot) {
    const std::string stamp = std::to_string(std::chrono::duration_cast<std::chrono::seconds>(
                                                 std::chrono::system_clock::now().time_since_epoch())
                                                 .count());
    m_pending_window_shots.push_back({resolve("pleno_" + stamp + "_window.png"), std::nullopt});
    save_render(resolve("pleno_" + stamp + "_render.png"));
    save_render(resolve("pleno_" + stamp + "_render.exr"));
  }
}

void Viewer::update_render_request(const Rect& vp) {
  if (!m_model || baked_mode()) return;  // the Baked mode draws with GL alone
  // Full-resolution size: the snapped view's own size, or the viewport's aspect; long side
  // capped by the resolution setting (and by the viewport in pixels).
  float scale_x = 1, scale_y = 1;
  glfwGetWindowContentScale(m_window, &scale_x, &scale_y);
  const int vp_long = int(std::max(vp.w * scale_x, vp.h * scale_y));
  const int cap = m_view.max_resolution > 0 ? std::min(m_view.max_resolution, std::max(64, vp_long)) : vp_long;
  int w = 0, h = 0;
  if (m_camera.snapped() && m_camera.state().snapped_intrinsics) {
    const Intrinsics& vi = *m_camera.state().snapped_intrinsics;
    const double s = std::min(1.0, double(cap) / std::max(vi.width, vi.height));
    w = std::max(1, int(std::lround(vi.width * s)));
    h = std::max(1, int(std::lround(vi.height * s)));
  } else {
    const double aspect = vp.w / std::max(1.0f, vp.h);
    if (aspect >= 1) {
      w = cap;
      h = std::max(1, int(std::lround(cap / aspect)));
    } else {
      h = cap;
      w = std::max(1, int(std::lround(cap * aspect)));
    }
  }
  RenderRequest r;
  r.model = m_model;
  r.intrinsics = m_camera.intrinsics(w, h);
  r.c2w = m_camera.pose();
  r.moving = m_camera_moved;
  r.normals = m_view.mode == RenderMode::kNormals;
  if (m_dataset) r.background = m_dataset->background;
  r.target_seconds = 1.0 / std::max(1.0f, m_view.target_fps);
  r.max_samples_per_ray = m_view.max_samples_per_ray;
  // While the camera moves and until the still view has refined to full resolution, rendering
  // gets at least kViewRenderShare of the CPU whatever the slider says; then the slider's split.
  const bool refined = !r.moving && view_refined();
  const float share = refined ? m_train_panel.share : std::min(m_train_panel.share, 1.0f - kViewRenderShare);
  if (share != m_applied_share) {
    m_session.set_training_share(share);
    m_applied_share = share;
  }
  r.training_share = m_state && m_state->training ? share : 0.0f;
  m_worker.submit(r);
}

void Viewer::poll_frame() {
  auto f = m_worker.frame();
  if (!f || f->serial == m_uploaded_serial) return;
  // Only the rows rendered since the last upload when it is the same pass of the same level
  // (a full-window level is 16 MB of float RGBA: copying it all for every band cost the UI
  // thread milliseconds per publish).
  const bool same_pass = m_frame && m_frame->level_id == f->level_id && m_frame->width == f->width &&
                         m_frame->height == f->height && m_frame->normals.empty() == f->normals.empty() &&
                         m_frame->rows_done <= f->rows_done;
  m_gl->image.upload(*f, same_pass ? m_frame->rows_done : 0, same_pass ? f->rows_done : f->height);
  m_frame = f;
  m_uploaded_serial = f->serial;
  if (f->has_depth_range) {
    m_depth_lo = f->depth_lo;
    m_depth_hi = f->depth_hi;
  }
  m_samples_max = f->samples_p99;
  if (m_view.auto_depth_range) {
    m_view.depth_lo = m_depth_lo;
    m_view.depth_hi = m_depth_hi;
  }
}

void Viewer::inspect_pixel(float mx, float my) {
  if (!m_frame || !m_model) return;
  // The ground-truth half shows the same camera: a click there inspects the same pixel.
  const Rect& r = m_side_by_side && m_truth_rect.contains(mx, my) ? m_truth_rect : m_image_rect;
  if (!r.contains(mx, my)) return;
  const RenderFrame& f = *m_frame;
  const float px = (mx - r.x) / r.w * f.width;
  const float py = (my - r.y) / r.h * f.height;
  const Ray ray = pixel_ray(f.intrinsics, f.c2w, px, py);
  m_inspect.has_ray = true;
  m_inspect.origin = ray.origin;
  m_inspect.direction = ray.direction;
  m_inspect.pixel = Eigen::Vector2f(px, py);
  const int ix = std::clamp(int(px), 0, f.width - 1), iy = std::clamp(int(py), 0, f.height - 1);
  m_inspect.render_depth = f.aux[(size_t(iy) * f.width + ix) * 2];
  m_inspect.probed_model = 0;  // probe now
  m_last_ray_probe = 0;
}

void Viewer::update_probes() {
  const double t = now_seconds();
  // Collect results.
  {
    std::lock_guard<std::mutex> lock(m_mail->mutex);
    if (m_mail->ray) {
      m_inspect.profile = std::move(*m_mail->ray);
      m_mail->ray.reset();
    }
    if (m_mail->lobe) {
      m_inspect.lobe = std::move(*m_mail->lobe);
      m_mail->lobe.reset();
      const RadianceLobe& l = m_inspect.lobe;
      std::vector<uint8_t> px(size_t(l.width) * l.height * 4);
      for (size_t i = 0; i < size_t(l.width) * l.height; ++i) {
        for (int c = 0; c < 3; ++c) px[i * 4 + c] = uint8_t(std::lround(std::clamp(l.rgb[i * 3 + c], 0.0f, 1.0f) * 255));
        px[i * 4 + 3] = 255;
      }
      m_gl->lobe.upload_rgba8(l.width, l.height, px.data(), true);
    }
    if (m_mail->slice) {
      m_inspect.slice = std::move(*m_mail->slice);
      m_mail->slice.reset();
      const DensitySlice& s = m_inspect.slice;
      std::vector<float> v = s.sigma;
      float hi = s.max_sigma;
      if (m_inspect.slice_log) {
        for (float& x : v) x = std::log1p(x);
        hi = std::log1p(hi);
      }
      std::vector<uint8_t> px = ramp_image(v, 0.0f, std::max(1e-3f, hi));
      // Alpha follows density so the in-scene plane is see-through where empty.
      for (size_t i = 0; i < v.size(); ++i) px[i * 4 + 3] = uint8_t(std::lround(std::clamp(v[i] / std::max(1e-3f, hi), 0.0f, 1.0f) * 255));
      m_gl->slice.upload_rgba8(s.width, s.height, px.data(), true);
    }
    if (m_mail->occupancy) {
      m_occupancy = std::move(*m_mail->occupancy);
      m_mail->occupancy.reset();
    }
  }
  if (!m_model) return;
  auto model = m_model;
  auto mail = m_mail;
  if (m_inspect.has_ray && m_inspect.probed_model != m_model_version && t - m_last_ray_probe > kProbeInterval &&
      !m_worker.pending("ray")) {
    const Eigen::Vector3f o = m_inspect.origin, d = m_inspect.direction;
    m_worker.post("ray", [model, mail, o, d] {
      RayProfile p = probe_ray(*model, o, d);
      RadianceLobe lobe;
      if (p.valid) lobe = probe_lobe(*model, p.point);
      std::lock_guard<std::mutex> lock(mail->mutex);
      mail->ray = std::move(p);
      mail->lobe = std::move(lobe);
    });
    m_inspect.probed_model = m_model_version;
    m_last_ray_probe = t;
  }
  if (m_inspect.slice_on && !m_worker.pending("slice") &&
      (m_inspect.sliced_model != m_model_version || m_slice_axis_probed != m_inspect.slice_axis ||
       m_slice_offset_probed != m_inspect.slice_offset)) {
    const int axis = m_inspect.slice_axis;
    const float off = m_inspect.slice_offset;
    m_worker.post("slice", [model, mail, axis, off] {
      DensitySlice s = probe_slice(*model, axis, off);
      std::lock_guard<std::mutex> lock(mail->mutex);
      mail->slice = std::move(s);
    });
    m_inspect.sliced_model = m_model_version;
    m_slice_axis_probed = axis;
    m_slice_offset_probed = off;
  }
  if (m_view.mode == RenderMode::kOccupancy && m_occ_model != m_model_version && t - m_last_occ_probe > 1.0 &&
      !m_worker.pending("occupancy")) {
    m_worker.post("occupancy", [model, mail] {
      OccupancyPoints p = occupancy_points(*model);
      std::lock_guard<std::mutex> lock(mail->mutex);
      mail->occupancy = std::move(p);
    });
    m_occ_model = m_model_version;
    m_last_occ_probe = t;
  }
}

void Viewer::build_overlay(GeometryBatch& b, bool) {
  if (!m_dataset) return;
  const Eigen::AlignedBox3f box = m_dataset->aabb.cast<float>();
  const float scale = box.sizes().maxCoeff();
  // While an import shows its model, the cameras drawn are its own (a different world from the
  // loaded dataset's; its sparse points replace the dataset's the same way).
  const auto imp = m_import.status();
  const bool import_shown = imp->running && imp->scene;
  if (m_view.show_box) b.box(box, Eigen::Vector4f(0.85f, 0.85f, 0.9f, 0.8f));
  if (m_view.show_cameras && !import_shown) {
    const float depth = 0.08f * scale;
    for (size_t i = 0; i < m_dataset->train.size(); ++i) {
      const bool sel = m_snap.split == 0 && m_snap.index == int(i);
      if (sel) continue;  // the camera we look through
      b.frustum(m_dataset->train[i].intrinsics, m_dataset->train[i].c2w, depth, Eigen::Vector4f(0.35f, 0.65f, 1.0f, 0.75f));
    }
    for (size_t i = 0; i < m_dataset->test.size(); ++i) {
      const bool sel = m_snap.split == 1 && m_snap.index == int(i);
      if (sel) continue;
      b.frustum(m_dataset->test[i].intrinsics, m_dataset->test[i].c2w, depth, Eigen::Vector4f(1.0f, 0.6f, 0.2f, 0.85f));
    }
  }
  if (m_path.show_in_scene && !m_path.path.keys.empty()) add_path_geometry(b, m_path, scale);
  if (m_inspect.has_ray && m_inspect.profile.valid) {
    const RayProfile& p = m_inspect.profile;
    const Eigen::Vector4f ray_col(1.0f, 0.95f, 0.3f, 0.9f);
    if (!p.t.empty()) b.line(p.origin + p.direction * p.t.front(), p.origin + p.direction * p.t.back(), ray_col);
    b.cross(p.point, 0.03f * scale, Eigen::Vector4f(1.0f, 0.2f, 0.9f, 1.0f));
    b.points.push_back({{p.point.x(), p.point.y(), p.point.z()}, {1.0f, 0.2f, 0.9f, 1.0f}});
    const RadianceLobe& l = m_inspect.lobe;
    if (m_inspect.lobe_in_scene && l.valid) {
      // Radius follows brightness: r = size * (0.3 + luminance); colour is the radiance itself.
      const float size = 0.035f * scale * m_inspect.lobe_scale;
      auto vertex = [&](int i, int j) {
        const int ii = ((i % l.width) + l.width) % l.width;
        const int jj = std::clamp(j, 0, l.height - 1);
        const float* c = &l.rgb[(size_t(jj) * l.width + ii) * 3];
        const float lum = 0.2126f * c[0] + 0.7152f * c[1] + 0.0722f * c[2];
        const Eigen::Vector3f pos = l.point + lobe_direction(ii, jj, l.width, l.height) * (size * (0.3f + lum));
        return ColoredVertex{{pos.x(), pos.y(), pos.z()}, {c[0], c[1], c[2], 0.75f}};
      };
      for (int j = 0; j + 1 < l.height; ++j)
        for (int i = 0; i < l.width; ++i) {
          const ColoredVertex a = vertex(i, j), bb = vertex(i + 1, j), c = vertex(i + 1, j + 1), d = vertex(i, j + 1);
          b.triangles.insert(b.triangles.end(), {a, bb, c, a, c, d});
        }
    }
  }
  if (m_view.mode == RenderMode::kOccupancy) {
    const float lo = box.min().z(), hi = box.max().z();
    for (size_t i = 0; i + 2 < m_occupancy.xyz.size(); i += 3) {
      const auto c = ramp_color((m_occupancy.xyz[i + 2] - lo) / std::max(1e-6f, hi - lo));
      b.points.push_back({{m_occupancy.xyz[i], m_occupancy.xyz[i + 1], m_occupancy.xyz[i + 2]}, {c[0], c[1], c[2], 0.8f}});
    }
  }
}

void Viewer::draw_scene(const Rect& vp) {
  if (baked_mode()) {
    // The whole viewport at the framebuffer's resolution, every frame.
    int win_w = 0, win_h = 0, fb_w = 0, fb_h = 0;
    glfwGetWindowSize(m_window, &win_w, &win_h);
    glfwGetFramebufferSize(m_window, &fb_w, &fb_h);
    const float sx = float(fb_w) / std::max(1, win_w), sy = float(fb_h) / std::max(1, win_h);
    m_image_rect = vp;
    m_side_by_side = false;
    if (!m_baked || !m_baked->ready()) return;
    const int w = std::max(1, int(std::lround(vp.w * sx))), h = std::max(1, int(std::lround(vp.h * sy)));
    glViewport(GLint(std::lround(vp.x * sx)), GLint(std::lround((win_h - vp.y - vp.h) * sy)), w, h);
    glEnable(GL_SCISSOR_TEST);
    glScissor(GLint(std::lround(vp.x * sx)), GLint(std::lround((win_h - vp.y - vp.h) * sy)), w, h);
    const Eigen::Vector3f bg = m_baked_scene ? m_baked_scene->background : Eigen::Vector3f(1, 1, 1);
    glClearColor(bg.x(), bg.y(), bg.z(), 1.0f);
    glClear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT);
    glDisable(GL_SCISSOR_TEST);
    m_baked->set_max_degree(m_bake_panel.draw_degree);
    m_baked->draw(m_camera.pose(), m_camera.intrinsics(w, h));
    return;
  }
  if (!m_frame || m_frame->width <= 0) return;
  const RenderFrame& f = *m_frame;
  int win_w = 0, win_h = 0, fb_w = 0, fb_h = 0;
  glfwGetWindowSize(m_window, &win_w, &win_h);
  glfwGetFramebufferSize(m_window, &fb_w, &fb_h);
  const float sx = float(fb_w) / std::max(1, win_w), sy = float(fb_h) / std::max(1, win_h);
  auto set_viewport = [&](const Rect& r) {
    glViewport(GLint(std::lround(r.x * sx)), GLint(std::lround((win_h - r.y - r.h) * sy)), GLsizei(std::lround(r.w * sx)),
               GLsizei(std::lround(r.h * sy)));
  };
  const float aspect = float(f.width) / float(f.height);
  m_side_by_side = m_snap.index >= 0 && m_gl->image.has_truth() && m_view.truth == TruthDisplay::kSideBySide;
  if (m_side_by_side) {
    m_image_rect = letterbox(Rect{vp.x, vp.y, vp.w * 0.5f, vp.h}, aspect);
    m_truth_rect = letterbox(Rect{vp.x + vp.w * 0.5f, vp.y, vp.w * 0.5f, vp.h}, aspect);
  } else {
    m_image_rect = letterbox(vp, aspect);
  }
  const float scene = m_dataset ? float(m_dataset->aabb.sizes().maxCoeff()) : 3.0f;
  ImagePassParams p;
  p.mode = m_view.mode;
  p.depth_lo = m_view.depth_lo;
  p.depth_hi = m_view.depth_hi;
  p.samples_max = m_samples_max;
  p.error_gain = m_view.error_gain;
  p.blend_truth = m_snap.index >= 0 && m_view.truth == TruthDisplay::kBlend;
  p.blend = m_view.blend;
  p.z_near = 0.01f * scene;
  p.z_far = 100.0f * scene;
  set_viewport(m_image_rect);
  m_gl->image.draw(f, p);

  const Eigen::Matrix4f mvp = projection_from_intrinsics(f.intrinsics, p.z_near, p.z_far) * view_from_pose(f.c2w);
  GeometryBatch batch;
  build_overlay(batch, true);
  m_gl->overlay.draw(batch, mvp, m_view.mode == RenderMode::kOccupancy ? 3.0f : 8.0f, &m_gl->image.depth());
  // Sparse point clouds and an import's cameras, with small points.
  GeometryBatch cloud;
  add_import_geometry(cloud);
  if (m_view.show_points && !m_import.running()) cloud.points.insert(cloud.points.end(), m_dataset_points.begin(), m_dataset_points.end());
  if (!cloud.points.empty() || !cloud.lines.empty()) m_gl->overlay.draw(cloud, mvp, 3.0f, &m_gl->image.depth());
  if (m_inspect.slice_on && m_inspect.slice.valid && m_dataset) {
    Eigen::Vector3f corners[4];
    const float uv[4][2] = {{0, 1}, {1, 1}, {1, 0}, {0, 0}};  // texture v runs top-down
    for (int k = 0; k < 4; ++k)
      corners[k] = slice_point(m_dataset->aabb, m_inspect.slice.axis, m_inspect.slice.offset, uv[k][0], uv[k][1]);
    m_gl->overlay.draw_quad(corners, m_gl->slice, mvp, 0.85f);
  }
  if (m_side_by_side) {
    set_viewport(m_truth_rect);
    m_gl->image.draw_truth();
  }
}

void Viewer::draw_viewport_hud(const Rect& vp) {
  ImDrawList* dl = ImGui::GetForegroundDrawList();
  char buf[256];
  const RenderFrame* f = m_frame.get();
  if (baked_mode()) {
    const bool have = m_baked && m_baked->ready();
    std::snprintf(buf, sizeof(buf), "%s  %s  |  UI frame %.1f ms (p99 %.1f)", render_mode_label(m_view.mode),
                  have ? (std::to_string(m_baked->triangles()) + " triangles, " + std::to_string(int(vp.w)) + "x" +
                          std::to_string(int(vp.h)))
                             .c_str()
                       : (m_baked_error.empty() ? "no baked scene yet: Bake for fly-through" : m_baked_error.c_str()),
                  m_frame_work.median() * 1e3, m_frame_work.p99() * 1e3);
  } else {
    std::snprintf(buf, sizeof(buf), "%s  %s%s  |  UI frame %.1f ms (p99 %.1f)", render_mode_label(m_view.mode),
                  f ? (std::to_string(f->width) + "x" + std::to_string(f->height)).c_str() : "-",
                  f ? (f->refined ? " refined" : f->complete ? " refining" : " rendering") : "",
                  m_frame_work.median() * 1e3, m_frame_work.p99() * 1e3);
  }
  dl->AddRectFilled(ImVec2(vp.x + 8, vp.y + 8), ImVec2(vp.x + 16 + ImGui::CalcTextSize(buf).x, vp.y + 30),
                    IM_COL32(0, 0, 0, 150), 3);
  dl->AddText(ImVec2(vp.x + 12, vp.y + 11), IM_COL32(230, 230, 235, 255), buf);
  if (m_state) {
    // Before this session's first step there is no PSNR to show (a loaded snapshot's step count is).
    const std::string psnr = m_state->history.empty() ? std::string() : strprintf("  PSNR %.2f dB", m_state->last_psnr);
    std::snprintf(buf, sizeof(buf), "%s step %lld  %.1f s%s%s", m_state->training ? "training" : "paused",
                  (long long)m_state->step, m_state->train_seconds, psnr.c_str(),
                  m_camera.state().fly ? "  |  FLY: WASD QE, drag to look" : "");
    dl->AddRectFilled(ImVec2(vp.x + 8, vp.y + 34), ImVec2(vp.x + 16 + ImGui::CalcTextSize(buf).x, vp.y + 56),
                      IM_COL32(0, 0, 0, 150), 3);
    dl->AddText(ImVec2(vp.x + 12, vp.y + 37), IM_COL32(230, 230, 235, 255), buf);
    if (!m_state->error.empty()) {
      std::snprintf(buf, sizeof(buf), "error: %s", shown_paths(m_state->error).c_str());
      const float y = vp.y + vp.h - 34;
      dl->AddRectFilled(ImVec2(vp.x + 8, y), ImVec2(vp.x + 16 + ImGui::CalcTextSize(buf).x, y + 24), IM_COL32(120, 20, 20, 220), 3);
      dl->AddText(ImVec2(vp.x + 12, y + 4), IM_COL32(255, 235, 235, 255), buf);
    }
  }
  if (m_side_by_side) {
    dl->AddText(ImVec2(m_image_rect.x + 6, m_image_rect.y + m_image_rect.h + 4), IM_COL32(200, 200, 210, 255), "render");
    dl->AddText(ImVec2(m_truth_rect.x + 6, m_truth_rect.y + m_truth_rect.h + 4), IM_COL32(200, 200, 210, 255),
                "ground truth");
  }
}

void Viewer::take_screenshots() {
  if (m_pending_window_shots.empty()) return;
  int fb_w = 0, fb_h = 0;
  glfwGetFramebufferSize(m_window, &fb_w, &fb_h);
  std::vector<uint8_t> px(size_t(fb_w) * fb_h * 3);
  glPixelStorei(GL_PACK_ALIGNMENT, 1);
  glReadBuffer(GL_BACK);
  glReadPixels(0, 0, fb_w, fb_h, GL_RGB, GL_UNSIGNED_BYTE, px.data());
  ImageU8 img(fb_w, fb_h, 3);
  for (int y = 0; y < fb_h; ++y)
    std::copy_n(&px[size_t(fb_h - 1 - y) * fb_w * 3], size_t(fb_w) * 3, &img.data[size_t(y) * fb_w * 3]);
  int win_w = 0, win_h = 0;
  glfwGetWindowSize(m_window, &win_w, &win_h);
  const float sx = float(fb_w) / std::max(1, win_w), sy = float(fb_h) / std::max(1, win_h);
  for (const auto& [path, rect] : m_pending_window_shots) {
    try {
      ImageU8 out = img;
      if (rect && rect->w >= 1 && rect->h >= 1) {
        const int x0 = std::clamp(int(rect->x * sx), 0, fb_w - 1), y0 = std::clamp(int(rect->y * sy), 0, fb_h - 1);
        const int w = std::clamp(int(rect->w * sx), 1, fb_w - x0), h = std::clamp(int(rect->h * sy), 1, fb_h - y0);
        out = ImageU8(w, h, 3);
        for (int y = 0; y < h; ++y)
          std::copy_n(&img.data[(size_t(y0 + y) * fb_w + x0) * 3], size_t(w) * 3, &out.data[size_t(y) * w * 3]);
      }
      ensure_parent_dir(path);
      write_png(path, out);
      m_last_screenshot = path;
      log_info("wrote " + path);
    } catch (const std::exception& e) {
      m_last_screenshot = std::string("failed: ") + e.what();
    }
  }
  m_pending_window_shots.clear();
}

void Viewer::save_render(const std::string& path) {
  if (!m_frame || m_frame->width <= 0) return;
  const RenderFrame& f = *m_frame;
  try {
    ensure_parent_dir(path);
    ImageF rgba(f.width, f.height, 4);
    rgba.data = f.rgba;
    if (has_extension(path, ".exr")) {
      std::vector<float> depth(size_t(f.width) * f.height);
      for (size_t i = 0; i < depth.size(); ++i) depth[i] = f.aux[i * 2];
      write_exr(path, make_exr(rgba, &depth));
    } else {
      ImageF rgb(f.width, f.height, 3);
      for (size_t i = 0; i < size_t(f.width) * f.height; ++i)
        for (int c = 0; c < 3; ++c) rgb.data[i * 3 + c] = f.rgba[i * 4 + c];
      write_image(path, rgb);
    }
    m_last_screenshot = path;
  } catch (const std::exception& e) {
    m_last_screenshot = std::string("failed: ") + e.what();
  }
}

void Viewer::show_camera(const Pose& c2w, const Intrinsics& intrinsics) {
  if (m_snap.index >= 0) {
    m_snap.index = -1;
    m_gl->image.set_truth(nullptr);
  }
  m_camera.snap_to(c2w, intrinsics);
  m_camera_moved = true;
}

void Viewer::pause_training_for_render() {
  if (m_state && m_state->training) {
    m_session.set_training(false);
    m_resume_training_after_render = true;
  }
}

void Viewer::update_path(double dt) {
  advance_path_preview(*this, dt);
  const auto job = m_render_job.status();
  if (job->finished && job->serial != m_render_job_seen) {
    m_render_job_seen = job->serial;
    if (m_resume_training_after_render) {
      m_session.set_training(true);
      m_resume_training_after_render = false;
    }
    if (!job->error.empty()) log_warn("render failed: " + job->error);
    else if (job->cancelled) log_info("render cancelled: " + job->output);
    else log_info("render wrote " + job->output);
  }
}

bool Viewer::script_render_refined() { return m_model && view_refined(); }

bool Viewer::view_refined() const {
  // Full resolution reached for the current camera (training may already be re-rendering it).
  return m_frame && m_frame->full_res_once && m_frame->c2w == m_camera.pose();
}

bool Viewer::script_view_settled() {
  return m_model && m_state && !m_state->training && m_session.idle() && view_refined() &&
         m_worker.settled(m_model.get());
}

bool Viewer::script_session_idle() { return m_state && !m_state->busy && m_session.idle(); }

int run_viewer(const ViewerOptions& options) {
  Viewer viewer(options);
  viewer.init();
  return viewer.run();
}

void Viewer::set_baked(std::shared_ptr<const BakedScene> scene, bool frame_camera) {
  if (!scene || !m_baked) return;
  try {
    m_baked->upload(*scene);
  } catch (const std::exception& e) {
    m_baked_error = e.what();
    return;
  }
  m_baked_scene = std::move(scene);
  m_baked_error.clear();
  m_view.mode = RenderMode::kBaked;
  if (frame_camera) {
    // Frame the mesh: its bounding sphere fills ~85% of the smaller field of view.
    Eigen::AlignedBox3d b;
    const Mesh& m = m_baked_scene->mesh;
    for (int64_t i = 0; i < m.vertex_count(); ++i)
      b.extend(Eigen::Vector3d(m.positions[size_t(i) * 3], m.positions[size_t(i) * 3 + 1], m.positions[size_t(i) * 3 + 2]));
    const double r = std::max(1e-6, 0.5 * b.sizes().norm());
    const double fov = m_camera.state().fov_y;
    m_camera.set_home(b.center(), 1.15 * r / std::sin(0.5 * fov),
                      m_baked_scene->z_up ? Eigen::Vector3d(0, 0, 1) : Eigen::Vector3d(0, 1, 0));
    m_camera_moved = true;
  }
}

void Viewer::start_bake() {
  if (!m_model) return;
  BakeOptions o;
  o.triangles = m_bake_panel.triangles;
  o.texture_size = m_bake_panel.texture_size;
  o.degree = m_bake_panel.degree;
  // The training photographs refine the textures as `pleno bake --data` does.
  if (m_dataset) add_training_views(*m_dataset, &o);
  m_bake.start(m_model, o, m_bake_panel.out_path, m_dataset ? m_dataset->background : Eigen::Vector3f(1, 1, 1));
}

void Viewer::poll_bake() {
  const auto st = m_bake.status();
  if (st->running || st->serial == m_bake_seen) return;
  m_bake_seen = st->serial;
  if (st->scene) set_baked(st->scene, m_baked_scene == nullptr && !m_model);
  if (!st->error.empty()) log_info("bake failed: " + st->error);
}

void Viewer::bench_orbit(double t) {
  // One turn every 8 seconds around the home target at the home distance and elevation.
  const CameraState& cs = m_camera.state();
  m_camera.reset();
  const Eigen::Vector3d target = m_camera.state().target, off = m_camera.state().eye - target;
  const Eigen::Vector3d up = cs.world_up;
  const double a = 2 * M_PI * t / 8.0;
  const Eigen::Vector3d rotated = Eigen::AngleAxisd(a, up) * off;
  m_camera.set_pose(target + rotated, target);
  m_camera_moved = true;
}

void Viewer::finish_bench() {
  std::vector<double> f = m_bench_frames;  // after the warm-up frames
  // CPU time per frame over the same frames: what the frame costs the machine, which (unlike
  // the wall time) hardly changes when other processes compete for the cores.
  const double cpu_ms = f.empty() ? 0.0 : (m_bench_cpu.back() - m_bench_cpu_start) * 1e3 / double(f.size());
  std::sort(f.begin(), f.end());
  double total = 0;
  for (double x : f) total += x;
  const double median = f.empty() ? 0 : f[f.size() / 2];
  const double p99 = f.empty() ? 0 : f[std::min(f.size() - 1, size_t(double(f.size()) * 0.99))];
  int fb_w = 0, fb_h = 0;
  glfwGetFramebufferSize(m_window, &fb_w, &fb_h);
  std::printf("{\"fps\": %.2f, \"frame_ms_median\": %.3f, \"frame_ms_p99\": %.3f, \"cpu_ms_per_frame\": %.3f, "
              "\"width\": %d, \"height\": %d, \"triangles\": %lld}\n",
              total > 0 ? double(f.size()) / total : 0.0, median * 1e3, p99 * 1e3, cpu_ms, fb_w, fb_h,
              (long long)(m_baked ? m_baked->triangles() : 0));
  std::fflush(stdout);
}

}  // namespace pleno::ui
