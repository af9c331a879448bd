#pragma once
// World-space overlays drawn in GL over the CPU render: dataset camera frustums, the scene box,
// the inspected ray and its 3D point, the radiance lobe, the density-slice plane, occupied grid
// cells. Geometry is collected per frame into a batch and drawn twice: faintly without depth
// test (so hidden parts stay readable), then fully where it is in front of the render's surface
// (so the scene occludes it). Main thread only.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <vector>

#include "core/camera/camera.h"
#include "ui/gl_util.h"

namespace pleno::ui {

struct ColoredVertex {
  float pos[3];
  float color[4];
};

struct GeometryBatch {
  std::vector<ColoredVertex> lines;      // pairs
  std::vector<ColoredVertex> triangles;  // triples
  std::vector<ColoredVertex> points;

  void clear() {
    lines.clear();
    triangles.clear();
    points.clear();
  }
  void line(const Eigen::Vector3f& a, const Eigen::Vector3f& b, const Eigen::Vector4f& color);
  void box(const Eigen::AlignedBox3f& box, const Eigen::Vector4f& color);
  // A frustum of depth `depth` (world units) for a camera, with an "up" tick on its top edge.
  void frustum(const Intrinsics& intr, const Pose& c2w, float depth, const Eigen::Vector4f& color);
  void cross(const Eigen::Vector3f& p, float size, const Eigen::Vector4f& color);
};

class OverlayRenderer {
 public:
  OverlayRenderer();
  ~OverlayRenderer();
  OverlayRenderer(const OverlayRenderer&) = delete;
  OverlayRenderer& operator=(const OverlayRenderer&) = delete;

  // mvp: column-major projection * view. occluder: the render's window depth under mvp over the
  // current viewport (rows top-down; ImagePass::depth()), or none.
  void draw(const GeometryBatch& batch, const Eigen::Matrix4f& mvp, float point_size, const Texture* occluder);
  // A textured quad (corners in order bottom-left, bottom-right, top-right, top-left).
  void draw_quad(const Eigen::Vector3f corners[4], const Texture& tex, const Eigen::Matrix4f& mvp, float alpha);

 private:
  void draw_pass(const GeometryBatch& batch, float alpha);
  ShaderProgram m_lines;
  ShaderProgram m_slice;
  GLuint m_vao = 0, m_vbo = 0;
  GLuint m_quad_vao = 0, m_quad_vbo = 0;
};

}  // namespace pleno::ui
