#version 330 core
// Shades one CPU-rendered frame in a render mode, at the frame's own resolution into an
// offscreen target (rows top-down, as the frame stores them): the colour shown, and the frame's
// expected depth as window depth under the overlay projection (1 where there is no surface), which
// the overlays test themselves against. Runs only when a frame's rows or the mode change; each UI
// frame then only draws the shaded texture (shaders/blit_frag.glsl).
in vec2 v_uv;
layout(location = 0) out vec4 o_color;
layout(location = 1) out float o_depth;

uniform sampler2D u_color;    // rgb composited on the background, a = opacity
uniform sampler2D u_aux;      // r = expected depth (world units along the unit ray), g = samples
uniform sampler2D u_normals;  // world-space unit normal, 0 where none
uniform sampler2D u_truth;    // ground-truth rgb of the snapped view
uniform int u_mode;           // 0 rgb, 1 depth, 2 opacity, 3 normals, 4 samples, 5 error, 6 occupancy
uniform int u_blend_truth;    // blend the render over the ground truth
uniform float u_blend;        // weight of the ground truth when blending
uniform int u_has_truth;
uniform vec2 u_depth_range;   // world units mapped to the ends of the colormap
uniform float u_samples_max;
uniform float u_error_gain;
uniform vec4 u_intr;          // fx, fy, cx, cy of the frame, pixels
uniform vec2 u_size;          // frame size, pixels
uniform vec2 u_clip;          // near, far of the overlay projection

// A perceptually ordered ramp (dark blue -> cyan -> yellow -> dark red), piecewise linear.
vec3 ramp(float x) {
  x = clamp(x, 0.0, 1.0);
  vec3 c0 = vec3(0.05, 0.03, 0.25), c1 = vec3(0.10, 0.35, 0.85), c2 = vec3(0.15, 0.80, 0.85);
  vec3 c3 = vec3(0.95, 0.90, 0.25), c4 = vec3(0.95, 0.45, 0.10), c5 = vec3(0.55, 0.05, 0.05);
  float s = x * 5.0;
  if (s < 1.0) return mix(c0, c1, s);
  if (s < 2.0) return mix(c1, c2, s - 1.0);
  if (s < 3.0) return mix(c2, c3, s - 2.0);
  if (s < 4.0) return mix(c3, c4, s - 3.0);
  return mix(c4, c5, s - 4.0);
}

void main() {
  vec2 tc = v_uv;  // the target is stored like the frame, row 0 at the top
  vec4 c = texture(u_color, tc);
  vec2 aux = texture(u_aux, tc).rg;
  float depth = aux.r;
  vec3 rgb = c.rgb;
  if (u_mode == 1) {
    float d = (depth - u_depth_range.x) / max(1e-6, u_depth_range.y - u_depth_range.x);
    rgb = (c.a > 0.05 && depth < 1e30) ? ramp(d) : vec3(0.08);
  } else if (u_mode == 2) {
    rgb = vec3(c.a);
  } else if (u_mode == 3) {
    vec3 n = texture(u_normals, tc).rgb;
    rgb = dot(n, n) > 0.0 ? n * 0.5 + 0.5 : vec3(0.08);
  } else if (u_mode == 4) {
    rgb = ramp(sqrt(aux.g / max(1.0, u_samples_max)));
  } else if (u_mode == 5) {
    if (u_has_truth != 0) {
      vec3 t = texture(u_truth, tc).rgb;
      rgb = ramp(u_error_gain * length(c.rgb - t) / sqrt(3.0));
    } else {
      rgb = c.rgb * 0.3;
    }
  } else if (u_mode == 6) {
    rgb = c.rgb * 0.35;
  }
  if (u_has_truth != 0 && u_blend_truth != 0) rgb = mix(rgb, texture(u_truth, tc).rgb, u_blend);
  o_color = vec4(rgb, 1.0);

  float frag_depth = 1.0;
  if (c.a > 0.5 && depth < 1e30) {
    vec2 px = tc * u_size;
    vec3 dir = normalize(vec3((px.x - u_intr.z) / u_intr.x, -(px.y - u_intr.w) / u_intr.y, -1.0));
    float zc = depth * dir.z;  // camera z, negative in front
    float n = u_clip.x, f = u_clip.y;
    float ndc = (-(f + n) / (f - n) * zc - 2.0 * f * n / (f - n)) / -zc;
    frag_depth = clamp(ndc * 0.5 + 0.5, 0.0, 1.0);
  }
  o_depth = frag_depth;
}
