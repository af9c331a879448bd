#version 330 core
// rgb(d) = diffuse(uv) + sum_k c_k(uv) (B_k(d) - mean_k(n)), core/export/baked_scene.h: the view
// terms are stored as round(128 + 127 c / scale) in the layers of one texture array.
in vec3 v_world;
in vec3 v_normal;
in vec2 v_uv;
in vec3 v_colour;
uniform sampler2D u_diffuse;
uniform sampler2DArray u_view;
uniform int u_textured;  // 0: vertex colours
uniform int u_degree;    // 0, 1, 2
uniform float u_scale[8];
uniform vec3 u_eye;      // world
out vec4 frag;
void main() {
  vec3 c = u_textured != 0 ? texture(u_diffuse, v_uv).rgb : v_colour;
  if (u_degree > 0) {
    vec3 d = normalize(v_world - u_eye);
    vec3 n = v_normal;
    float len = length(n);
    n = len > 0.0 ? n / len : vec3(0.0);
    float b[8];
    b[0] = d.x + 0.5 * n.x;
    b[1] = d.y + 0.5 * n.y;
    b[2] = d.z + 0.5 * n.z;
    b[3] = d.x * d.y;
    b[4] = d.y * d.z;
    b[5] = d.x * d.z;
    b[6] = d.x * d.x - d.y * d.y;
    b[7] = 3.0 * d.z * d.z - 1.0;
    int nb = u_degree == 1 ? 3 : 8;
    for (int k = 0; k < nb; ++k) {
      vec3 t = texture(u_view, vec3(v_uv, float(k))).rgb;
      c += (t * 255.0 - 128.0) * (u_scale[k] / 127.0) * b[k];
    }
  }
  frag = vec4(clamp(c, 0.0, 1.0), 1.0);
}
