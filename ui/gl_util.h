#pragma once
#include <vector>
// Small RAII wrappers over the GL objects the viewer uses. Main thread only (GL context).
#include <string>

#include "ui/gl.h"

namespace pleno::ui {

// A linked vertex + fragment program. Throws pleno::Error with the compiler log on failure.
class ShaderProgram {
 public:
  ShaderProgram() = default;
  ShaderProgram(const char* vertex_src, const char* fragment_src, const std::string& name);
  ~ShaderProgram();
  ShaderProgram(ShaderProgram&& o) noexcept;
  ShaderProgram& operator=(ShaderProgram&& o) noexcept;
  ShaderProgram(const ShaderProgram&) = delete;
  ShaderProgram& operator=(const ShaderProgram&) = delete;

  GLuint id() const { return m_id; }
  void use() const { glUseProgram(m_id); }
  GLint uniform(const char* name) const { return glGetUniformLocation(m_id, name); }

 private:
  GLuint m_id = 0;
};

// A 2D texture holding float or byte pixels; reallocated when the size or format changes.
class Texture {
 public:
  Texture() = default;
  ~Texture();
  Texture(const Texture&) = delete;
  Texture& operator=(const Texture&) = delete;

  // data: [height, width, channels] interleaved floats, row 0 at the top (flipped by the
  // shaders' texture coordinates, not here). channels 1..4.
  void upload(int width, int height, int channels, const float* data, bool linear_filter);
  // Rows [y0, y1) of a width x height image (data points at row 0); the texture is resized (and
  // its other rows left undefined) when its size or format differs.
  void upload_rows(int width, int height, int channels, const float* data, int y0, int y1, bool linear_filter);
  // The whole texture read back as `channels` floats per texel, rows from 0 (tests).
  std::vector<float> read(int channels) const;
  // 8-bit RGBA pixels, row 0 at the top.
  void upload_rgba8(int width, int height, const unsigned char* data, bool linear_filter);
  // Storage only (contents undefined), e.g. for a render target.
  void allocate(int width, int height, GLint internal_format, bool linear_filter) {
    ensure(width, height, internal_format, linear_filter);
  }
  GLuint id() const { return m_id; }
  int width() const { return m_width; }
  int height() const { return m_height; }
  bool valid() const { return m_id != 0 && m_width > 0; }

 private:
  void ensure(int width, int height, GLint internal_format, bool linear_filter);
  GLuint m_id = 0;
  int m_width = 0, m_height = 0;
  GLint m_format = 0;
};

}  // namespace pleno::ui
