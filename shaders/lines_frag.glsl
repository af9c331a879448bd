#version 330 core
// Overlay geometry. With u_occlude set, fragments behind the rendered surface are dropped: the
// frame's window depth (u_depth, rows top-down, written by the image pass) is sampled under this
// fragment, whose position in the image is its window position inside u_viewport.
in vec4 v_color;
out vec4 o_color;
uniform float u_alpha;  // global opacity (hidden geometry is drawn again faintly)
uniform int u_occlude;
uniform sampler2D u_depth;
uniform vec4 u_viewport;  // x, y, width, height of the image in window pixels (GL origin)
void main() {
  if (u_occlude != 0) {
    vec2 uv = (gl_FragCoord.xy - u_viewport.xy) / u_viewport.zw;
    if (gl_FragCoord.z > texture(u_depth, vec2(uv.x, 1.0 - uv.y)).r) discard;
  }
  o_color = vec4(v_color.rgb, v_color.a * u_alpha);
}
