#include "ui/image_pass.h"

#include <algorithm>
#include <cmath>

#include "core/util/error.h"
#include "pleno_shaders.h"
#include "ui/camera_controller.h"

namespace pleno::ui {

ImagePass::ImagePass()
    : m_shade(k_shader_image_vert, k_shader_image_frag, "image"), m_blit(k_shader_image_vert, k_shader_blit_frag, "blit") {
  glGenVertexArrays(1, &m_vao);  // core profile needs a bound VAO even without attributes
  glGenFramebuffers(1, &m_fbo);
  attach_targets(1, 1);  // a driver that cannot render to them fails here, at start-up
}

void ImagePass::attach_targets(int width, int height) {
  m_shaded.allocate(width, height, GL_RGBA8, false);
  m_depth.allocate(width, height, GL_R32F, false);
  glBindFramebuffer(GL_FRAMEBUFFER, m_fbo);
  glFramebufferTexture2D(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT0, GL_TEXTURE_2D, m_shaded.id(), 0);
  glFramebufferTexture2D(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT1, GL_TEXTURE_2D, m_depth.id(), 0);
  const GLenum bufs[2] = {GL_COLOR_ATTACHMENT0, GL_COLOR_ATTACHMENT1};
  glDrawBuffers(2, bufs);
  const GLenum status = glCheckFramebufferStatus(GL_FRAMEBUFFER);
  glBindFramebuffer(GL_FRAMEBUFFER, 0);
  if (status != GL_FRAMEBUFFER_COMPLETE)
    throw Error(error_text("image pass", "framebuffer (RGBA8 + R32F targets)",
                           "incomplete, status " + std::to_string(status)));
}

ImagePass::~ImagePass() {
  glDeleteFramebuffers(1, &m_fbo);
  glDeleteVertexArrays(1, &m_vao);
}

void ImagePass::upload(const RenderFrame& f, int y0, int y1) {
  if (f.width <= 0 || f.height <= 0) return;
  m_color.upload_rows(f.width, f.height, 4, f.rgba.data(), y0, y1, false);
  m_aux.upload_rows(f.width, f.height, 2, f.aux.data(), y0, y1, false);
  if (!f.normals.empty()) m_normals.upload_rows(f.width, f.height, 3, f.normals.data(), y0, y1, false);
  y0 = std::max(0, y0);
  y1 = std::min(f.height, y1);
  if (y1 <= y0) return;
  if (m_dirty_y1 <= m_dirty_y0) {
    m_dirty_y0 = y0;
    m_dirty_y1 = y1;
  } else {
    m_dirty_y0 = std::min(m_dirty_y0, y0);
    m_dirty_y1 = std::max(m_dirty_y1, y1);
  }
}

void ImagePass::set_truth(const ImageF* rgb) {
  m_has_truth = rgb != nullptr && !rgb->empty();
  if (m_has_truth) m_truth.upload(rgb->width, rgb->height, rgb->channels, rgb->data.data(), true);
  m_shaded_valid = false;  // error and blend modes read it
}

void ImagePass::shade(const RenderFrame& f, const ImagePassParams& p, int y0, int y1) {
  const bool resized = m_shaded.width() != f.width || m_shaded.height() != f.height;
  if (resized) {
    attach_targets(f.width, f.height);
    y0 = 0;
    y1 = f.height;
  }
  GLint viewport[4];
  glGetIntegerv(GL_VIEWPORT, viewport);
  glBindFramebuffer(GL_FRAMEBUFFER, m_fbo);
  glViewport(0, 0, f.width, f.height);
  glEnable(GL_SCISSOR_TEST);
  glScissor(0, y0, f.width, y1 - y0);  // target rows are stored top-down, like the frame's

  m_shade.use();
  const Texture* tex[4] = {&m_color, &m_aux, &m_normals, &m_truth};
  const char* names[4] = {"u_color", "u_aux", "u_normals", "u_truth"};
  for (int i = 0; i < 4; ++i) {
    glActiveTexture(GL_TEXTURE0 + i);
    glBindTexture(GL_TEXTURE_2D, tex[i]->id());
    glUniform1i(m_shade.uniform(names[i]), i);
  }
  glActiveTexture(GL_TEXTURE0);
  glUniform1i(m_shade.uniform("u_mode"), int(p.mode));
  glUniform1i(m_shade.uniform("u_blend_truth"), p.blend_truth ? 1 : 0);
  glUniform1f(m_shade.uniform("u_blend"), p.blend);
  glUniform1i(m_shade.uniform("u_has_truth"), m_has_truth ? 1 : 0);
  glUniform2f(m_shade.uniform("u_depth_range"), p.depth_lo, p.depth_hi);
  glUniform1f(m_shade.uniform("u_samples_max"), p.samples_max);
  glUniform1f(m_shade.uniform("u_error_gain"), p.error_gain);
  glUniform4f(m_shade.uniform("u_intr"), float(f.intrinsics.fx), float(f.intrinsics.fy), float(f.intrinsics.cx),
              float(f.intrinsics.cy));
  glUniform2f(m_shade.uniform("u_size"), float(f.width), float(f.height));
  glUniform2f(m_shade.uniform("u_clip"), p.z_near, p.z_far);
  draw_quad();

  glDisable(GL_SCISSOR_TEST);
  glBindFramebuffer(GL_FRAMEBUFFER, 0);
  glViewport(viewport[0], viewport[1], viewport[2], viewport[3]);
}

void ImagePass::draw_quad() {
  glDisable(GL_DEPTH_TEST);
  glDisable(GL_BLEND);
  glBindVertexArray(m_vao);
  glDrawArrays(GL_TRIANGLE_STRIP, 0, 4);
  glBindVertexArray(0);
}

void ImagePass::blit(const Texture& tex) {
  m_blit.use();
  glActiveTexture(GL_TEXTURE0);
  glBindTexture(GL_TEXTURE_2D, tex.id());
  glUniform1i(m_blit.uniform("u_tex"), 0);
  draw_quad();
}

void ImagePass::draw(const RenderFrame& f, const ImagePassParams& p) {
  if (f.width <= 0 || f.height <= 0) return;
  const bool full = !m_shaded_valid || !(p == m_shaded_params) || m_shaded.width() != f.width ||
                    m_shaded.height() != f.height;
  if (full) {
    shade(f, p, 0, f.height);
  } else if (m_dirty_y1 > m_dirty_y0) {
    shade(f, p, m_dirty_y0, m_dirty_y1);
  }
  m_shaded_valid = true;
  m_shaded_params = p;
  m_dirty_y0 = m_dirty_y1 = 0;
  blit(m_shaded);
}

void ImagePass::draw_truth() {
  if (m_has_truth) blit(m_truth);
}

std::string ImagePass::verify(const RenderFrame& f) const {
  const size_t w = size_t(f.width), n = w * size_t(f.height);
  auto where = [&](size_t i) { return "texel " + std::to_string(i) + " (row " + std::to_string(i / w) + ")"; };
  const std::vector<float> color = m_color.read(4);
  if (color.size() != n * 4)
    return "colour texture holds " + std::to_string(color.size()) + " floats, the frame " + std::to_string(n * 4);
  for (size_t i = 0; i < color.size(); ++i)
    if (!(color[i] == f.rgba[i]) && !(std::isnan(color[i]) && std::isnan(f.rgba[i])))
      return where(i / 4) + " of the colour texture differs from the frame: " + std::to_string(color[i]) + " vs " +
             std::to_string(f.rgba[i]);
  if (!m_shaded_valid) return "";
  const std::vector<float> shaded = m_shaded.read(4), depth = m_depth.read(1);
  if (shaded.size() != n * 4 || depth.size() != n) return "the shaded images are not at the frame's size";
  const ImagePassParams& p = m_shaded_params;
  const Eigen::Matrix4f mvp = projection_from_intrinsics(f.intrinsics, p.z_near, p.z_far) * view_from_pose(f.c2w);
  for (size_t i = 0; i < n; ++i) {
    if (p.mode == RenderMode::kRgb && !p.blend_truth)
      for (int c = 0; c < 3; ++c) {
        const float want = std::clamp(f.rgba[i * 4 + c], 0.0f, 1.0f);
        if (!(std::fabs(shaded[i * 4 + c] - want) <= 1.01f / 255.0f))
          return where(i) + " of the shaded image differs from the frame: " + std::to_string(shaded[i * 4 + c]) +
                 " vs " + std::to_string(want);
      }
    const float d = f.aux[i * 2];
    float want = 1.0f;
    if (f.rgba[i * 4 + 3] > 0.5f && d < 1e30f) {
      const Eigen::Vector2d px(double(i % w) + 0.5, double(i / w) + 0.5);
      const Eigen::Vector3d world = f.c2w.leftCols<3>() * pixel_to_camera_direction(f.intrinsics, px) * double(d) +
                                    f.c2w.col(3);
      const Eigen::Vector4f clip = mvp * Eigen::Vector4f(float(world.x()), float(world.y()), float(world.z()), 1.0f);
      want = std::clamp(0.5f * clip.z() / clip.w() + 0.5f, 0.0f, 1.0f);
    }
    if (!(std::fabs(depth[i] - want) <= 1e-4f))
      return where(i) + " of the depth image is " + std::to_string(depth[i]) + ", the frame's depth projects to " +
             std::to_string(want);
  }
  return "";
}

}  // namespace pleno::ui
