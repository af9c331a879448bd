#version 330 core
// Draws a texture stored with row 0 at the top over the whole viewport.
in vec2 v_uv;
out vec4 o_color;
uniform sampler2D u_tex;
void main() { o_color = vec4(texture(u_tex, vec2(v_uv.x, 1.0 - v_uv.y)).rgb, 1.0); }
