#pragma once
// Shows a CPU-rendered frame in one of the render modes. The frame is shaded at its own
// resolution into an offscreen RGBA8 image (plus the frame's window depth for the overlays) only
// when new rows arrive or the shading changes; every UI frame then draws that one small texture.
// On software GL (llvmpipe) this is what keeps a UI frame cheap: the expensive per-mode shader
// runs over the frame's pixels once, not over the window's pixels sixty times a second.
// Main thread only.
#include <string>

#include "core/image/image.h"
#include "ui/gl_util.h"
#include "ui/render_worker.h"
#include "ui/viewer_state.h"

namespace pleno::ui {

struct ImagePassParams {
  RenderMode mode = RenderMode::kRgb;
  float depth_lo = 0, depth_hi = 1;
  float samples_max = 64;
  float error_gain = 4;
  bool blend_truth = false;  // the render blended over the ground truth
  float blend = 0.5f;        // weight of the ground truth when blending
  float z_near = 0.01f, z_far = 100.0f;  // of the overlay projection, for the depth image
  bool operator==(const ImagePassParams&) const = default;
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
  // Tests: reads back what GL holds and checks it against the frame the last draw showed: the
  // uploaded colour bit for bit, the shaded image (RGB mode) to 8 bits and the depth image against
  // the frame's depths projected on the CPU. "" when all agree, else what differs first.
  std::string verify(const RenderFrame& frame) const;
  // Draws the frame, shaded with p, over the current viewport (shading it first if needed).
  void draw(const RenderFrame& frame, const ImagePassParams& p);
  // Draws the ground truth over the current viewport.
  void draw_truth();
  // The frame's window depth under the overlay projection of the last draw, rows top-down, 1
  // where there is no surface (R32F, frame resolution).
  const Texture& depth() const { return m_depth; }

 private:
  // (Re)allocates the shading targets at width x height and attaches them; throws when the
  // framebuffer is incomplete.
  void attach_targets(int width, int height);
  void shade(const RenderFrame& frame, const ImagePassParams& p, int y0, int y1);
  void blit(const Texture& tex);
  void draw_quad();  // the viewport-filling quad with the bound program, no depth test or blending

  ShaderProgram m_shade, m_blit;
  GLuint m_vao = 0, m_fbo = 0;
  Texture m_color, m_aux, m_normals, m_truth;
  Texture m_shaded, m_depth;  // shading targets
  bool m_has_truth = false;
  int m_dirty_y0 = 0, m_dirty_y1 = 0;  // frame rows uploaded since they were last shaded
  bool m_shaded_valid = false;
  ImagePassParams m_shaded_params;
};

}  // namespace pleno::ui
