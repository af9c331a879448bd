#version 330 core
in vec2 v_uv;
out vec4 o_color;
uniform sampler2D u_tex;  // RGBA8 heatmap, row 0 at the top
uniform float u_alpha;
void main() {
  vec4 c = texture(u_tex, vec2(v_uv.x, 1.0 - v_uv.y));
  o_color = vec4(c.rgb, u_alpha * (0.35 + 0.65 * c.a));
}
