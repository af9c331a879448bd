#include "ui/overlay.h"

#include <cstddef>

#include "core/camera/rays.h"
#include "pleno_shaders.h"

namespace pleno::ui {

void GeometryBatch::line(const Eigen::Vector3f& a, const Eigen::Vector3f& b, const Eigen::Vector4f& c) {
  lines.push_back({{a.x(), a.y(), a.z()}, {c[0], c[1], c[2], c[3]}});
  lines.push_back({{b.x(), b.y(), b.z()}, {c[0], c[1], c[2], c[3]}});
}

void GeometryBatch::box(const Eigen::AlignedBox3f& b, const Eigen::Vector4f& c) {
  for (int i = 0; i < 8; ++i)
    for (int a = 0; a < 3; ++a) {
      const int j = i ^ (1 << a);
      if (j > i) line(b.corner(Eigen::AlignedBox3f::CornerType(i)), b.corner(Eigen::AlignedBox3f::CornerType(j)), c);
    }
}

void GeometryBatch::frustum(const Intrinsics& intr, const Pose& c2w, float depth, const Eigen::Vector4f& c) {
  const Eigen::Vector3f o = c2w.col(3).cast<float>();
  const double px[4][2] = {{0, 0}, {double(intr.width), 0}, {double(intr.width), double(intr.height)}, {0, double(intr.height)}};
  Eigen::Vector3f corner[4];
  for (int k = 0; k < 4; ++k) {
    const Ray r = pixel_ray(intr, c2w, px[k][0], px[k][1]);
    // Depth along the optical axis, so the far face is a flat rectangle.
    const float along = r.direction.dot(-c2w.col(2).cast<float>());
    corner[k] = o + r.direction * (depth / std::max(1e-3f, along));
  }
  for (int k = 0; k < 4; ++k) {
    line(o, corner[k], c);
    line(corner[k], corner[(k + 1) % 4], c);
  }
  // Up tick: a small triangle above the top edge (corners 0 and 1 are the top).
  const Eigen::Vector3f mid = 0.5f * (corner[0] + corner[1]);
  const Eigen::Vector3f up = c2w.col(1).cast<float>() * (0.25f * (corner[0] - corner[1]).norm());
  line(corner[0] + 0.3f * (corner[1] - corner[0]), mid + up, c);
  line(corner[1] + 0.3f * (corner[0] - corner[1]), mid + up, c);
}

void GeometryBatch::cross(const Eigen::Vector3f& p, float s, const Eigen::Vector4f& c) {
  for (int a = 0; a < 3; ++a) {
    Eigen::Vector3f d = Eigen::Vector3f::Zero();
    d[a] = s;
    line(p - d, p + d, c);
  }
}

OverlayRenderer::OverlayRenderer()
    : m_lines(k_shader_lines_vert, k_shader_lines_frag, "lines"), m_slice(k_shader_slice_vert, k_shader_slice_frag, "slice") {
  glGenVertexArrays(1, &m_vao);
  glGenBuffers(1, &m_vbo);
  glBindVertexArray(m_vao);
  glBindBuffer(GL_ARRAY_BUFFER, m_vbo);
  glEnableVertexAttribArray(0);
  glVertexAttribPointer(0, 3, GL_FLOAT, GL_FALSE, sizeof(ColoredVertex), (void*)offsetof(ColoredVertex, pos));
  glEnableVertexAttribArray(1);
  glVertexAttribPointer(1, 4, GL_FLOAT, GL_FALSE, sizeof(ColoredVertex), (void*)offsetof(ColoredVertex, color));
  glGenVertexArrays(1, &m_quad_vao);
  glGenBuffers(1, &m_quad_vbo);
  glBindVertexArray(m_quad_vao);
  glBindBuffer(GL_ARRAY_BUFFER, m_quad_vbo);
  glBufferData(GL_ARRAY_BUFFER, sizeof(float) * 5 * 4, nullptr, GL_DYNAMIC_DRAW);
  glEnableVertexAttribArray(0);
  glVertexAttribPointer(0, 3, GL_FLOAT, GL_FALSE, sizeof(float) * 5, (void*)0);
  glEnableVertexAttribArray(1);
  glVertexAttribPointer(1, 2, GL_FLOAT, GL_FALSE, sizeof(float) * 5, (void*)(sizeof(float) * 3));
  glBindVertexArray(0);
}

OverlayRenderer::~OverlayRenderer() {
  glDeleteBuffers(1, &m_vbo);
  glDeleteVertexArrays(1, &m_vao);
  glDeleteBuffers(1, &m_quad_vbo);
  glDeleteVertexArrays(1, &m_quad_vao);
}

void OverlayRenderer::draw_pass(const GeometryBatch& batch, float alpha) {
  glUniform1f(m_lines.uniform("u_alpha"), alpha);
  auto draw = [&](const std::vector<ColoredVertex>& v, GLenum prim) {
    if (v.empty()) return;
    glBufferData(GL_ARRAY_BUFFER, GLsizeiptr(v.size() * sizeof(ColoredVertex)), v.data(), GL_STREAM_DRAW);
    glDrawArrays(prim, 0, GLsizei(v.size()));
  };
  draw(batch.triangles, GL_TRIANGLES);
  draw(batch.points, GL_POINTS);
  draw(batch.lines, GL_LINES);
}

void OverlayRenderer::draw(const GeometryBatch& batch, const Eigen::Matrix4f& mvp, float point_size,
                           const Texture* occluder) {
  m_lines.use();
  glUniformMatrix4fv(m_lines.uniform("u_mvp"), 1, GL_FALSE, mvp.data());
  glUniform1f(m_lines.uniform("u_point_size"), point_size);
  GLint viewport[4];
  glGetIntegerv(GL_VIEWPORT, viewport);
  glUniform4f(m_lines.uniform("u_viewport"), float(viewport[0]), float(viewport[1]), float(viewport[2]),
              float(viewport[3]));
  glActiveTexture(GL_TEXTURE0);
  glBindTexture(GL_TEXTURE_2D, occluder ? occluder->id() : 0);
  glUniform1i(m_lines.uniform("u_depth"), 0);
  glBindVertexArray(m_vao);
  glBindBuffer(GL_ARRAY_BUFFER, m_vbo);
  glEnable(GL_BLEND);
  glBlendFunc(GL_SRC_ALPHA, GL_ONE_MINUS_SRC_ALPHA);
  glEnable(GL_PROGRAM_POINT_SIZE);
  glDisable(GL_DEPTH_TEST);
  glUniform1i(m_lines.uniform("u_occlude"), 0);
  draw_pass(batch, 0.22f);
  // Then fully where in front of the rendered surface, and of the overlay drawn before it.
  glUniform1i(m_lines.uniform("u_occlude"), occluder && occluder->valid() ? 1 : 0);
  glEnable(GL_DEPTH_TEST);
  glDepthFunc(GL_LEQUAL);
  draw_pass(batch, 1.0f);
  glDisable(GL_DEPTH_TEST);
  glBindVertexArray(0);
}

void OverlayRenderer::draw_quad(const Eigen::Vector3f corners[4], const Texture& tex, const Eigen::Matrix4f& mvp,
                                float alpha) {
  const float uv[4][2] = {{0, 0}, {1, 0}, {1, 1}, {0, 1}};
  const int order[6] = {0, 1, 2, 0, 2, 3};
  float v[6 * 5];
  for (int k = 0; k < 6; ++k) {
    const int i = order[k];
    for (int a = 0; a < 3; ++a) v[k * 5 + a] = corners[i][a];
    v[k * 5 + 3] = uv[i][0];
    v[k * 5 + 4] = uv[i][1];
  }
  m_slice.use();
  glUniformMatrix4fv(m_slice.uniform("u_mvp"), 1, GL_FALSE, mvp.data());
  glUniform1f(m_slice.uniform("u_alpha"), alpha);
  glUniform1i(m_slice.uniform("u_tex"), 0);
  glActiveTexture(GL_TEXTURE0);
  glBindTexture(GL_TEXTURE_2D, tex.id());
  glBindVertexArray(m_quad_vao);
  glBindBuffer(GL_ARRAY_BUFFER, m_quad_vbo);
  glBufferData(GL_ARRAY_BUFFER, sizeof(v), v, GL_STREAM_DRAW);
  glEnable(GL_BLEND);
  glBlendFunc(GL_SRC_ALPHA, GL_ONE_MINUS_SRC_ALPHA);
  glDisable(GL_DEPTH_TEST);
  glDrawArrays(GL_TRIANGLES, 0, 6);
  glBindVertexArray(0);
}

}  // namespace pleno::ui
