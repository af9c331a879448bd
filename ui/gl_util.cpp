#include "ui/gl_util.h"

#include <algorithm>

#include <utility>
#include <vector>

#include "core/util/error.h"

namespace pleno::ui {

namespace {
// Texture formats by channel count (index 0 unused).
constexpr GLint kInternalFormat[5] = {0, GL_R32F, GL_RG32F, GL_RGB32F, GL_RGBA32F};
constexpr GLenum kPixelFormat[5] = {0, GL_RED, GL_RG, GL_RGB, GL_RGBA};

GLuint compile(GLenum type, const char* src, const std::string& name) {
  GLuint s = glCreateShader(type);
  glShaderSource(s, 1, &src, nullptr);
  glCompileShader(s);
  GLint ok = 0;
  glGetShaderiv(s, GL_COMPILE_STATUS, &ok);
  if (!ok) {
    char log[4096] = {};
    glGetShaderInfoLog(s, sizeof(log) - 1, nullptr, log);
    glDeleteShader(s);
    throw Error(error_text(name, type == GL_VERTEX_SHADER ? "vertex shader" : "fragment shader", log));
  }
  return s;
}
}  // namespace

ShaderProgram::ShaderProgram(const char* vertex_src, const char* fragment_src, const std::string& name) {
  GLuint vs = compile(GL_VERTEX_SHADER, vertex_src, name);
  GLuint fs = compile(GL_FRAGMENT_SHADER, fragment_src, name);
  m_id = glCreateProgram();
  glAttachShader(m_id, vs);
  glAttachShader(m_id, fs);
  glLinkProgram(m_id);
  glDeleteShader(vs);
  glDeleteShader(fs);
  GLint ok = 0;
  glGetProgramiv(m_id, GL_LINK_STATUS, &ok);
  if (!ok) {
    char log[4096] = {};
    glGetProgramInfoLog(m_id, sizeof(log) - 1, nullptr, log);
    glDeleteProgram(m_id);
    m_id = 0;
    throw Error(error_text(name, "link", log));
  }
}

ShaderProgram::~ShaderProgram() {
  if (m_id) glDeleteProgram(m_id);
}
ShaderProgram::ShaderProgram(ShaderProgram&& o) noexcept : m_id(std::exchange(o.m_id, 0)) {}
ShaderProgram& ShaderProgram::operator=(ShaderProgram&& o) noexcept {
  if (this != &o) {
    if (m_id) glDeleteProgram(m_id);
    m_id = std::exchange(o.m_id, 0);
  }
  return *this;
}

Texture::~Texture() {
  if (m_id) glDeleteTextures(1, &m_id);
}

void Texture::ensure(int width, int height, GLint internal_format, bool linear_filter) {
  if (!m_id) glGenTextures(1, &m_id);
  glBindTexture(GL_TEXTURE_2D, m_id);
  const GLint filter = linear_filter ? GL_LINEAR : GL_NEAREST;
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, filter);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, filter);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_S, GL_CLAMP_TO_EDGE);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_T, GL_CLAMP_TO_EDGE);
  if (width != m_width || height != m_height || internal_format != m_format) {
    m_width = width;
    m_height = height;
    m_format = internal_format;
    glTexImage2D(GL_TEXTURE_2D, 0, internal_format, width, height, 0, GL_RGBA, GL_FLOAT, nullptr);
  }
}

void Texture::upload(int width, int height, int channels, const float* data, bool linear_filter) {
  upload_rows(width, height, channels, data, 0, height, linear_filter);
}

void Texture::upload_rows(int width, int height, int channels, const float* data, int y0, int y1,
                          bool linear_filter) {
  if (width <= 0 || height <= 0 || channels < 1 || channels > 4) return;
  ensure(width, height, kInternalFormat[channels], linear_filter);
  y0 = std::max(0, y0);
  y1 = std::min(height, y1);
  if (y1 <= y0) return;
  glPixelStorei(GL_UNPACK_ALIGNMENT, 1);
  glTexSubImage2D(GL_TEXTURE_2D, 0, 0, y0, width, y1 - y0, kPixelFormat[channels], GL_FLOAT,
                  data + size_t(y0) * size_t(width) * size_t(channels));
}

std::vector<float> Texture::read(int channels) const {
  std::vector<float> out;
  if (!valid() || channels < 1 || channels > 4) return out;
  out.resize(size_t(m_width) * size_t(m_height) * size_t(channels));
  glBindTexture(GL_TEXTURE_2D, m_id);
  glPixelStorei(GL_PACK_ALIGNMENT, 1);
  glGetTexImage(GL_TEXTURE_2D, 0, kPixelFormat[channels], GL_FLOAT, out.data());
  return out;
}

void Texture::upload_rgba8(int width, int height, const unsigned char* data, bool linear_filter) {
  if (width <= 0 || height <= 0) return;
  ensure(width, height, GL_RGBA8, linear_filter);
  glPixelStorei(GL_UNPACK_ALIGNMENT, 1);
  glTexSubImage2D(GL_TEXTURE_2D, 0, 0, 0, width, height, GL_RGBA, GL_UNSIGNED_BYTE, data);
}

}  // namespace pleno::ui
