#version 330 core
// The baked scene's triangles (core/export/baked_scene.h): world positions, outward normals,
// texture coordinates ((0, 0) = top-left texel, as uploaded), vertex colours when untextured.
layout(location = 0) in vec3 a_position;
layout(location = 1) in vec3 a_normal;
layout(location = 2) in vec2 a_uv;
layout(location = 3) in vec3 a_colour;
uniform mat4 u_mvp;
out vec3 v_world;
out vec3 v_normal;
out vec2 v_uv;
out vec3 v_colour;
void main() {
  v_world = a_position;
  v_normal = a_normal;
  v_uv = a_uv;
  v_colour = a_colour;
  gl_Position = u_mvp * vec4(a_position, 1.0);
}
