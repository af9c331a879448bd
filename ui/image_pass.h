#pragma once
// Draws a CPU-rendered frame into the current GL viewport in one of the render modes, writing
// the frame's expected depth to the GL depth buffer for the overlays. Main thread only.
#include "core/image.h"
#include "ui/gl_util.h"
#include "ui/render_worker.h"
#include "ui/viewer_state.h"

namespace pleno::ui {

struct ImagePassParams {
  RenderMode mode = RenderMode::kRgb;
  float depth_lo = 0, depth_hi = 1;
  float samples_max = 64;
  float error_gain = 4;
  int show_truth = 0;  // 0 render, 1 ground truth only, 2 blend
  float blend = 0.5f;
  float z_near = 0.01f, z_far = 100.0f;
  bool write_depth = true;
};

class ImagePass {
 public:
  ImagePass();
  ~ImagePass();
  ImagePass(const ImagePass&) = delete;
  ImagePass& operator=(const ImagePass&) = delete;

  // Rows [y0, y1) of the frame's images (all of them by default).
  void upload(const RenderFrame& frame, int y0 = 0, int y1 = 1 << 30);
  // Ground truth rgb [h, w, 3] of the snapped view (row 0 at the top), or none.
  void set_truth(const ImageF* rgb);
  bool has_truth() const { return m_has_truth; }
  // The uploaded colour image read back from GL, [h * w * 4] (tests: it must equal the frame).
  std::vector<float> read_color() const { return m_color.read(4); }
  void draw(const RenderFrame& frame, const ImagePassParams& p);

 private:
  ShaderProgram m_program;
  GLuint m_vao = 0;
  Texture m_color, m_aux, m_normals, m_truth;
  bool m_has_truth = false;
};

}  // namespace pleno::ui
