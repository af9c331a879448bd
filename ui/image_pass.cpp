#include "ui/image_pass.h"

#include "pleno_shaders.h"

namespace pleno::ui {

ImagePass::ImagePass() : m_program(k_shader_image_vert, k_shader_image_frag, "image") {
  glGenVertexArrays(1, &m_vao);  // core profile needs a bound VAO even without attributes
}

ImagePass::~ImagePass() { glDeleteVertexArrays(1, &m_vao); }

void ImagePass::upload(const RenderFrame& f, int y0, int y1) {
  if (f.width <= 0 || f.height <= 0) return;
  m_color.upload_rows(f.width, f.height, 4, f.rgba.data(), y0, y1, false);
  m_aux.upload_rows(f.width, f.height, 2, f.aux.data(), y0, y1, false);
  if (!f.normals.empty()) m_normals.upload_rows(f.width, f.height, 3, f.normals.data(), y0, y1, false);
}

void ImagePass::set_truth(const ImageF* rgb) {
  m_has_truth = rgb != nullptr && !rgb->empty();
  if (m_has_truth) m_truth.upload(rgb->width, rgb->height, rgb->channels, rgb->data.data(), true);
}

void ImagePass::draw(const RenderFrame& f, const ImagePassParams& p) {
  m_program.use();
  const Texture* tex[4] = {&m_color, &m_aux, &m_normals, &m_truth};
  const char* names[4] = {"u_color", "u_aux", "u_normals", "u_truth"};
  for (int i = 0; i < 4; ++i) {
    glActiveTexture(GL_TEXTURE0 + i);
    glBindTexture(GL_TEXTURE_2D, tex[i]->id());
    glUniform1i(m_program.uniform(names[i]), i);
  }
  glActiveTexture(GL_TEXTURE0);
  glUniform1i(m_program.uniform("u_mode"), int(p.mode));
  glUniform1i(m_program.uniform("u_show_truth"), p.show_truth);
  glUniform1f(m_program.uniform("u_blend"), p.blend);
  glUniform1i(m_program.uniform("u_has_truth"), m_has_truth ? 1 : 0);
  glUniform2f(m_program.uniform("u_depth_range"), p.depth_lo, p.depth_hi);
  glUniform1f(m_program.uniform("u_samples_max"), p.samples_max);
  glUniform1f(m_program.uniform("u_error_gain"), p.error_gain);
  glUniform4f(m_program.uniform("u_intr"), float(f.intrinsics.fx), float(f.intrinsics.fy), float(f.intrinsics.cx),
              float(f.intrinsics.cy));
  glUniform2f(m_program.uniform("u_size"), float(f.width), float(f.height));
  glUniform2f(m_program.uniform("u_clip"), p.z_near, p.z_far);
  glUniform1i(m_program.uniform("u_write_depth"), p.write_depth ? 1 : 0);
  glEnable(GL_DEPTH_TEST);
  glDepthFunc(GL_ALWAYS);
  glDisable(GL_BLEND);
  glBindVertexArray(m_vao);
  glDrawArrays(GL_TRIANGLE_STRIP, 0, 4);
  glBindVertexArray(0);
  glDepthFunc(GL_LESS);
  glDisable(GL_DEPTH_TEST);
}

}  // namespace pleno::ui
