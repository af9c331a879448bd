#version 330 core
// A full-viewport quad from gl_VertexID (no vertex buffer): uv (0,0) bottom-left, (1,1) top-right.
out vec2 v_uv;
void main() {
  vec2 p = vec2((gl_VertexID & 1) != 0 ? 1.0 : 0.0, (gl_VertexID & 2) != 0 ? 1.0 : 0.0);
  v_uv = p;
  gl_Position = vec4(p * 2.0 - 1.0, 0.0, 1.0);
}
