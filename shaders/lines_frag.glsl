#version 330 core
in vec4 v_color;
out vec4 o_color;
uniform float u_alpha;  // global opacity (hidden geometry is drawn again faintly)
void main() { o_color = vec4(v_color.rgb, v_color.a * u_alpha); }
