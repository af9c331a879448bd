#include "core/data/builtin_scene.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <string>

#include "core/util/error.h"
#include "core/util/log.h"
#include "core/util/random.h"
#include "core/util/thread_pool.h"

namespace pleno {
namespace {

using Vec3 = Eigen::Vector3d;

constexpr double kInf = std::numeric_limits<double>::infinity();
// Shadow rays start this far off the surface (scene units) so they do not hit their own surface.
constexpr double kShadowOffset = 1e-6;

struct Ray {
  Vec3 o;  // world space
  Vec3 d;  // world space, unit length
};

enum class Object { kNone, kSlab, kSphere, kCylinderSide, kCylinderCap, kTorus, kRod };

struct Hit {
  double t = kInf;
  Vec3 n = Vec3::Zero();  // outward unit normal, world space
  Object object = Object::kNone;
};

// ---- the scene, in world units (z up) ----
const Vec3 kSlabMin(-0.9, -0.9, -0.8), kSlabMax(0.9, 0.9, -0.6);
constexpr int kSlabTiles = 8;  // checker tiles per side on the slab top
const Vec3 kSphereCentre(-0.3, -0.25, -0.2);
constexpr double kSphereRadius = 0.4;
const Vec3 kCylinderBase(0.42, 0.38, -0.6);  // centre of the bottom cap
constexpr double kCylinderRadius = 0.2, kCylinderHeight = 0.95;
const Vec3 kTorusCentre(-0.22, -0.05, 0.42);
constexpr double kTorusMajor = 0.45, kTorusMinor = 0.035;
constexpr double kRodRadius = 0.018;
constexpr double kWireCubeSide = 0.42;
const Vec3 kWireCubeCentre(0.38, -0.48, -0.6 + 0.5 * kWireCubeSide + kRodRadius);
constexpr double kWireCubeYaw = 0.45;  // radians about +z

// Torus frame: w is the symmetry axis, tilted towards +x and -y.
struct Frame {
  Vec3 u, v, w;
};
Frame make_torus_frame() {
  Frame f;
  f.w = Vec3(0.35, -0.45, 1.0).normalized();
  f.u = Vec3(0, 0, 1).cross(f.w).normalized();
  f.v = f.w.cross(f.u);
  return f;
}
const Frame kTorusFrame = make_torus_frame();

struct Segment {
  Vec3 a, b;
};
struct WireCube {
  Segment edges[12];
  Vec3 centre;
  double bound_radius;
};
WireCube make_wire_cube() {
  WireCube c;
  c.centre = kWireCubeCentre;
  const double h = 0.5 * kWireCubeSide, cy = std::cos(kWireCubeYaw), sy = std::sin(kWireCubeYaw);
  auto corner = [&](int i) -> Vec3 {
    Vec3 p((i & 1) ? h : -h, (i & 2) ? h : -h, (i & 4) ? h : -h);
    return kWireCubeCentre + Vec3(cy * p.x() - sy * p.y(), sy * p.x() + cy * p.y(), p.z());
  };
  int k = 0;
  for (int i = 0; i < 8; ++i)
    for (int bit = 1; bit < 8; bit <<= 1)
      if (!(i & bit)) c.edges[k++] = {corner(i), corner(i | bit)};
  c.bound_radius = std::sqrt(3.0) * h + kRodRadius;
  return c;
}
const WireCube kWireCube = make_wire_cube();

// ---- analytic intersections. Each returns the nearest t in (t_min, t_max), or kInf. ----

// Entry/exit distances of the ray through a sphere; false when it misses.
bool sphere_span(const Ray& r, const Vec3& c, double radius, double* t0, double* t1) {
  const Vec3 oc = r.o - c;
  const double b = oc.dot(r.d), cc = oc.squaredNorm() - radius * radius;
  const double disc = b * b - cc;
  if (disc < 0) return false;
  const double s = std::sqrt(disc);
  *t0 = -b - s;
  *t1 = -b + s;
  return true;
}

double intersect_sphere(const Ray& r, const Vec3& c, double radius, double t_min, double t_max) {
  double t0, t1;
  if (!sphere_span(r, c, radius, &t0, &t1)) return kInf;
  if (t0 > t_min && t0 < t_max) return t0;
  if (t1 > t_min && t1 < t_max) return t1;
  return kInf;
}

double intersect_box(const Ray& r, const Vec3& lo, const Vec3& hi, double t_min, double t_max, Vec3* normal) {
  double t_near = -kInf, t_far = kInf;
  int near_axis = 0, far_axis = 0;
  for (int a = 0; a < 3; ++a) {
    if (r.d[a] == 0) {
      if (r.o[a] < lo[a] || r.o[a] > hi[a]) return kInf;
      continue;
    }
    double ta = (lo[a] - r.o[a]) / r.d[a], tb = (hi[a] - r.o[a]) / r.d[a];
    if (ta > tb) std::swap(ta, tb);
    if (ta > t_near) t_near = ta, near_axis = a;
    if (tb < t_far) t_far = tb, far_axis = a;
  }
  if (t_near > t_far) return kInf;
  double t;
  int axis;
  if (t_near > t_min && t_near < t_max)
    t = t_near, axis = near_axis;
  else if (t_far > t_min && t_far < t_max)
    t = t_far, axis = far_axis;
  else
    return kInf;
  // The face's outward normal: the side of the box the hit point is on along `axis`.
  const double p = r.o[axis] + t * r.d[axis];
  *normal = Vec3::Zero();
  (*normal)[axis] = (std::abs(p - hi[axis]) < std::abs(p - lo[axis])) ? 1.0 : -1.0;
  return t;
}

// Capped vertical cylinder: side and both flat caps.
double intersect_cylinder(const Ray& r, double t_min, double t_max, Vec3* normal, bool* on_cap) {
  const double z0 = kCylinderBase.z(), z1 = z0 + kCylinderHeight, rr = kCylinderRadius * kCylinderRadius;
  const double ox = r.o.x() - kCylinderBase.x(), oy = r.o.y() - kCylinderBase.y();
  double best = kInf;
  const double a = r.d.x() * r.d.x() + r.d.y() * r.d.y();
  if (a > 0) {
    const double b = ox * r.d.x() + oy * r.d.y(), c = ox * ox + oy * oy - rr;
    const double disc = b * b - a * c;
    if (disc >= 0) {
      const double s = std::sqrt(disc);
      for (double t : {(-b - s) / a, (-b + s) / a}) {
        if (!(t > t_min && t < t_max)) continue;
        const double z = r.o.z() + t * r.d.z();
        if (z < z0 || z > z1) continue;
        best = t;
        *normal = Vec3(ox + t * r.d.x(), oy + t * r.d.y(), 0).normalized();
        *on_cap = false;
        break;
      }
    }
  }
  if (r.d.z() != 0) {
    for (double zc : {z0, z1}) {
      const double t = (zc - r.o.z()) / r.d.z();
      if (!(t > t_min && t < t_max && t < best)) continue;
      const double x = ox + t * r.d.x(), y = oy + t * r.d.y();
      if (x * x + y * y > rr) continue;
      best = t;
      *normal = Vec3(0, 0, zc == z1 ? 1.0 : -1.0);
      *on_cap = true;
    }
  }
  return best;
}

// Capsule of radius kRodRadius around segment s: the nearest entry into the finite cylinder side
// or into either end sphere (for a ray starting outside, that is the entry into their union).
double intersect_rod(const Ray& r, const Segment& s, double t_min, double t_max, Vec3* normal) {
  const Vec3 axis = s.b - s.a;
  const double len = axis.norm();
  const Vec3 w = axis / len;
  const Vec3 oa = r.o - s.a;
  const Vec3 dp = r.d - r.d.dot(w) * w, op = oa - oa.dot(w) * w;
  double best = kInf;
  const double a = dp.squaredNorm();
  if (a > 1e-18) {
    const double b = op.dot(dp), c = op.squaredNorm() - kRodRadius * kRodRadius;
    const double disc = b * b - a * c;
    if (disc >= 0) {
      const double q = std::sqrt(disc);
      for (double t : {(-b - q) / a, (-b + q) / a}) {
        if (!(t > t_min && t < t_max)) continue;
        const double along = (oa + t * r.d).dot(w);
        if (along < 0 || along > len) continue;
        best = t;
        *normal = (op + t * dp).normalized();
        break;
      }
    }
  }
  for (const Vec3* c : {&s.a, &s.b}) {
    const double t = intersect_sphere(r, *c, kRodRadius, t_min, std::min(t_max, best));
    if (t < best) {
      best = t;
      *normal = (r.o + t * r.d - *c).normalized();
    }
  }
  return best;
}

// Real roots of the polynomial c[0] + c[1] x + ... + c[deg] x^deg in [lo, hi], ascending.
// Critical points (roots of the derivative, found recursively) split [lo, hi] into monotone
// pieces; each piece with a sign change holds exactly one root, found by safeguarded Newton.
// Tangential double roots (grazing rays) are not reported, which only affects a measure-zero set.
double poly_eval(const double* c, int deg, double x) {
  double v = c[deg];
  for (int i = deg - 1; i >= 0; --i) v = v * x + c[i];
  return v;
}

int poly_roots(const double* c, int deg, double lo, double hi, double* out) {
  if (deg == 1) {
    if (c[1] == 0) return 0;
    const double x = -c[0] / c[1];
    if (x < lo || x > hi) return 0;
    out[0] = x;
    return 1;
  }
  double dc[4];
  for (int i = 0; i < deg; ++i) dc[i] = (i + 1) * c[i + 1];
  double pts[6];
  pts[0] = lo;
  int n_pts = 1 + poly_roots(dc, deg - 1, lo, hi, pts + 1);
  pts[n_pts++] = hi;
  int n = 0;
  for (int k = 0; k + 1 < n_pts; ++k) {
    double a = pts[k], b = pts[k + 1];
    double fa = poly_eval(c, deg, a), fb = poly_eval(c, deg, b);
    if (fa == 0) {
      if (n == 0 || out[n - 1] != a) out[n++] = a;
      continue;
    }
    if (fb == 0 || (fa < 0) == (fb < 0)) continue;
    double x = 0.5 * (a + b);
    for (int it = 0; it < 100; ++it) {
      const double fx = poly_eval(c, deg, x);
      if (fx == 0) break;
      if ((fx < 0) == (fa < 0))
        a = x;
      else
        b = x;
      const double dfx = poly_eval(dc, deg - 1, x);
      double next = (dfx != 0) ? x - fx / dfx : 0.5 * (a + b);
      if (!(next > a && next < b)) next = 0.5 * (a + b);
      if (std::abs(next - x) <= 1e-13 * (1.0 + std::abs(x)) || b - a <= 1e-14 * (1.0 + std::abs(x))) {
        x = next;
        break;
      }
      x = next;
    }
    out[n++] = x;
  }
  if (poly_eval(c, deg, hi) == 0 && (n == 0 || out[n - 1] != hi)) out[n++] = hi;
  return n;
}

double intersect_torus(const Ray& r, double t_min, double t_max, Vec3* normal) {
  // Local frame: torus centred at the origin around z. Restrict to the span inside the bounding
  // sphere and the slab |z| <= minor radius, then restart the ray there for a well-conditioned
  // quartic in a short parameter range.
  const Vec3 oc = r.o - kTorusCentre;
  const Vec3 o(oc.dot(kTorusFrame.u), oc.dot(kTorusFrame.v), oc.dot(kTorusFrame.w));
  const Vec3 d(r.d.dot(kTorusFrame.u), r.d.dot(kTorusFrame.v), r.d.dot(kTorusFrame.w));
  double t0, t1;
  if (!sphere_span({o, d}, Vec3::Zero(), kTorusMajor + kTorusMinor, &t0, &t1)) return kInf;
  if (d.z() != 0) {
    double za = (-kTorusMinor - o.z()) / d.z(), zb = (kTorusMinor - o.z()) / d.z();
    if (za > zb) std::swap(za, zb);
    t0 = std::max(t0, za);
    t1 = std::min(t1, zb);
  } else if (std::abs(o.z()) > kTorusMinor) {
    return kInf;
  }
  t0 = std::max(t0, t_min);
  t1 = std::min(t1, t_max);
  if (!(t0 < t1)) return kInf;
  const Vec3 p0 = o + t0 * d;
  // (|p|^2 + R^2 - r^2)^2 = 4 R^2 (p_x^2 + p_y^2) with p = p0 + s d, |d| = 1.
  const double R2 = kTorusMajor * kTorusMajor, r2 = kTorusMinor * kTorusMinor;
  const double f = p0.dot(d), pp = p0.squaredNorm(), k = pp + R2 - r2;
  const double dz = d.z(), pz = p0.z();
  double c[5];
  c[4] = 1;
  c[3] = 4 * f;
  c[2] = 4 * f * f + 2 * k - 4 * R2 * (1 - dz * dz);
  c[1] = 4 * f * k - 8 * R2 * (f - pz * dz);
  c[0] = k * k - 4 * R2 * (pp - pz * pz);
  double roots[4];
  const int n = poly_roots(c, 4, 0.0, t1 - t0, roots);
  for (int i = 0; i < n; ++i) {
    const double t = t0 + roots[i];
    if (!(t > t_min && t < t_max)) continue;
    const Vec3 p = o + t * d;
    const Vec3 ring = kTorusMajor * Vec3(p.x(), p.y(), 0).normalized();
    const Vec3 nl = (p - ring).normalized();
    *normal = nl.x() * kTorusFrame.u + nl.y() * kTorusFrame.v + nl.z() * kTorusFrame.w;
    return t;
  }
  return kInf;
}

// Nearest hit in (t_min, t_max). With any_hit, returns at the first hit found (shadow rays).
Hit intersect_scene(const Ray& r, double t_min, double t_max, bool any_hit) {
  Hit h;
  h.t = t_max;
  Vec3 n;
  auto take = [&](double t, Object obj) {
    if (t < h.t) {
      h.t = t;
      h.n = n;
      h.object = obj;
    }
  };
  take(intersect_box(r, kSlabMin, kSlabMax, t_min, h.t, &n), Object::kSlab);
  if (any_hit && h.object != Object::kNone) return h;
  {
    const double t = intersect_sphere(r, kSphereCentre, kSphereRadius, t_min, h.t);
    if (t < h.t) n = (r.o + t * r.d - kSphereCentre) / kSphereRadius;
    take(t, Object::kSphere);
  }
  if (any_hit && h.object != Object::kNone) return h;
  {
    bool cap = false;
    const double t = intersect_cylinder(r, t_min, h.t, &n, &cap);
    take(t, cap ? Object::kCylinderCap : Object::kCylinderSide);
  }
  if (any_hit && h.object != Object::kNone) return h;
  take(intersect_torus(r, t_min, h.t, &n), Object::kTorus);
  if (any_hit && h.object != Object::kNone) return h;
  double b0, b1;
  if (sphere_span(r, kWireCube.centre, kWireCube.bound_radius, &b0, &b1) && b1 > t_min && b0 < h.t) {
    for (const Segment& s : kWireCube.edges) {
      take(intersect_rod(r, s, t_min, h.t, &n), Object::kRod);
      if (any_hit && h.object != Object::kNone) return h;
    }
  }
  if (h.object == Object::kNone) h.t = kInf;
  return h;
}

// ---- shading (linear RGB until the final sRGB encoding) ----

struct Light {
  Vec3 dir;     // towards the light, unit
  Vec3 colour;  // irradiance at normal incidence
};
const Light kLights[2] = {
    {Vec3(-0.45, -0.55, 0.70).normalized(), Vec3(1.05, 0.97, 0.86)},  // warm key
    {Vec3(0.70, 0.35, 0.45).normalized(), Vec3(0.30, 0.36, 0.46)},    // cool fill
};

// The surroundings seen in reflections: a sky gradient above, a dark floor below, blended
// smoothly across the horizon (a hard horizon line would be a needlessly sharp view-dependent
// feature for a radiance field to learn).
Vec3 environment(const Vec3& dir) {
  const Vec3 zenith(0.30, 0.50, 0.90), horizon(0.95, 0.90, 0.82), floor(0.12, 0.10, 0.09);
  const double z = std::clamp(dir.z(), -1.0, 1.0);
  const double up = std::sqrt(std::max(0.0, z));
  const Vec3 sky = (1 - up) * horizon + up * zenith;
  const double g = std::clamp((0.25 - z) / 0.5, 0.0, 1.0), w = g * g * (3 - 2 * g);  // smoothstep
  return (1 - w) * sky + w * floor;
}

// A random value in [0, 1) per unit cell of a 3D lattice (a hash of the cell's integer corner).
double cell_value(const Vec3& p) {
  uint64_t h = uint64_t(int64_t(std::floor(p.x()))) * 0x9E3779B97F4A7C15ull ^
               uint64_t(int64_t(std::floor(p.y()))) * 0xC2B2AE3D27D4EB4Full ^
               uint64_t(int64_t(std::floor(p.z()))) * 0x165667B19E3779F9ull;
  h ^= h >> 31;
  h *= 0xBF58476D1CE4E5B9ull;
  h ^= h >> 29;
  return unit_double(h);
}

// The surround's colour where the ray leaves towards unit direction u (linear RGB): the
// environment's sky and floor with a 36 x 18 latitude-longitude checker and a thin gold line every
// 30 degrees of azimuth, so parallax against it is visible from every camera, under
// random colour mosaics, so that it looks like no other part of itself: photos of it carry
// features a structure-from-motion matcher can tell apart (a bare checker repeats).
Vec3 surround_colour(const Vec3& u) {
  const double az = std::atan2(u.y(), u.x()), el = std::asin(std::clamp(u.z(), -1.0, 1.0));
  const double tile = std::numbers::pi / 18;
  const int parity = (int(std::floor(az / tile)) + int(std::floor(el / tile))) & 1;
  // Two random mosaics over the sphere (lattice cells cut by it: patches of many shapes with
  // sharp edges and corners), one tinting and one shading.
  const Vec3 tint(cell_value(9 * u + Vec3(0.5, 0, 0)), cell_value(9 * u + Vec3(0, 0.5, 100)),
                  cell_value(9 * u + Vec3(200, 0, 0.5)));
  const double shade = 0.3 + 0.9 * cell_value(23 * u + Vec3(0.25, 0.75, 0.5));
  Vec3 c = environment(u).cwiseProduct(Vec3::Constant(0.45) + 1.1 * tint) * ((parity ? 0.6 : 1.0) * shade);
  const double line = std::fabs(std::remainder(az, std::numbers::pi / 6));
  if (line < 0.012) c = Vec3(0.85, 0.62, 0.15);
  return c;
}

// Distance from `o` (inside the sphere) along unit d to the sphere of radius r around the origin.
double surround_distance(const Vec3& o, const Vec3& d, double r) {
  const double b = o.dot(d), c = o.squaredNorm() - r * r;
  return -b + std::sqrt(std::max(0.0, b * b - c));
}

// View-independent ambient light from the upper or lower hemisphere around n.
Vec3 ambient(const Vec3& n) {
  const double up = 0.5 + 0.5 * n.z();
  return up * Vec3(0.20, 0.23, 0.28) + (1 - up) * Vec3(0.07, 0.06, 0.05);
}

struct Material {
  Vec3 albedo;        // diffuse reflectance
  Vec3 f0;            // specular reflectance at normal incidence (Schlick)
  double shininess;   // Blinn-Phong exponent
  double reflection;  // weight of the Fresnel-weighted environment reflection
  double highlight;   // weight of the lights' Blinn-Phong highlights
};

Material material_at(const Hit& h, const Vec3& p) {
  switch (h.object) {
    case Object::kSlab: {
      const Vec3 cream(0.80, 0.74, 0.62), slate(0.12, 0.19, 0.32);
      const double tile = (kSlabMax.x() - kSlabMin.x()) / kSlabTiles;
      auto idx = [&](double v, double lo) { return int(std::floor((v - lo) / tile)); };
      bool light;
      if (h.n.z() != 0) {
        light = ((idx(p.x(), kSlabMin.x()) + idx(p.y(), kSlabMin.y())) & 1) == 0;
        if (h.n.z() < 0) light = false;
      } else {
        // Sides continue the top's columns, inverted so the edge reads as a checker too.
        const int i = (h.n.x() != 0) ? idx(p.y(), kSlabMin.y()) : idx(p.x(), kSlabMin.x());
        light = (i & 1) == 1;
      }
      return {light ? cream : slate, Vec3::Constant(0.04), 30.0, 0.15, 1.0};
    }
    case Object::kSphere:
      return {Vec3(0.70, 0.06, 0.04), Vec3::Constant(0.05), 180.0, 1.0, 5.0};
    case Object::kCylinderSide: {
      const double angle = std::atan2(p.y() - kCylinderBase.y(), p.x() - kCylinderBase.x());
      const int a = int(std::floor((angle + std::numbers::pi) / (2 * std::numbers::pi) * 12.0));
      const int b = int(std::floor((p.z() - kCylinderBase.z()) / (kCylinderHeight / 8.0)));
      const bool teal = ((a + b) & 1) == 0;
      return {teal ? Vec3(0.03, 0.38, 0.36) : Vec3(0.82, 0.80, 0.72), Vec3::Constant(0.04), 20.0, 0.1, 1.0};
    }
    case Object::kCylinderCap:
      return {Vec3(0.85, 0.45, 0.08), Vec3::Constant(0.04), 20.0, 0.1, 1.0};
    case Object::kTorus:  // gold metal: no diffuse, coloured specular
      return {Vec3(0.10, 0.07, 0.02), Vec3(1.0, 0.76, 0.33), 60.0, 1.0, 1.0};
    case Object::kRod:
      return {Vec3(0.05, 0.05, 0.06), Vec3::Constant(0.06), 60.0, 0.6, 2.0};
    case Object::kNone:
      break;
  }
  return {Vec3::Zero(), Vec3::Zero(), 1.0, 0.0, 0.0};
}

Vec3 schlick(const Vec3& f0, double cos_theta) {
  const double m = std::pow(std::clamp(1.0 - cos_theta, 0.0, 1.0), 5.0);
  return f0 + (Vec3::Ones() - f0) * m;
}

Vec3 shade(const Ray& r, const Hit& h) {
  const Vec3 p = r.o + h.t * r.d;
  Vec3 n = h.n;
  if (n.dot(r.d) > 0) n = -n;
  const Vec3 v = -r.d;
  const Material m = material_at(h, p);
  const double n_dot_v = std::max(0.0, n.dot(v));
  const Vec3 fresnel_v = schlick(m.f0, n_dot_v);
  Vec3 c = m.albedo.cwiseProduct(ambient(n));
  for (const Light& light : kLights) {
    const double n_dot_l = n.dot(light.dir);
    if (n_dot_l <= 0) continue;
    if (intersect_scene({p + kShadowOffset * n, light.dir}, 0.0, kInf, true).object != Object::kNone) continue;
    const Vec3 half = (light.dir + v).normalized();
    const double norm = (m.shininess + 8) / (8 * std::numbers::pi);
    const double spec = norm * std::pow(std::max(0.0, n.dot(half)), m.shininess);
    const Vec3 f = schlick(m.f0, std::max(0.0, half.dot(v)));
    c += (m.albedo * n_dot_l + m.highlight * spec * n_dot_l * f).cwiseProduct(light.colour);
  }
  const Vec3 refl = r.d - 2 * r.d.dot(n) * n;
  c += m.reflection * fresnel_v.cwiseProduct(environment(refl));
  return c;
}

float linear_to_srgb(double x) {
  x = std::clamp(x, 0.0, 1.0);
  return float(x <= 0.0031308 ? 12.92 * x : 1.055 * std::pow(x, 1.0 / 2.4) - 0.055);
}

// ---- cameras and images ----

void check_pinhole(const Intrinsics& k) {
  if (k.model != CameraModel::kPinhole || !k.distortion.is_zero())
    throw_error("builtin:default", "intrinsics",
                "the built-in renderer supports pinhole cameras without distortion only");
  if (k.width <= 0 || k.height <= 0 || !(k.fx > 0) || !(k.fy > 0))
    throw_error("builtin:default", "intrinsics", "expected a positive image size and focal lengths");
}

// Rows [y0, y1) of the image; `rgba` and `depth` are already sized.
void render_rows(const Intrinsics& k, const Pose& c2w, int supersample, int y0, int y1, ImageF* rgba,
                 std::vector<float>* depth, double surround) {
  const Eigen::Matrix3d rot = c2w.leftCols<3>();
  const Vec3 origin = c2w.col(3);
  const int s = supersample;
  const double inv_n = 1.0 / (s * s);
  for (int y = y0; y < y1; ++y) {
    for (int x = 0; x < k.width; ++x) {
      Vec3 sum = Vec3::Zero();
      double t_sum = 0;
      int hits = 0;
      for (int sy = 0; sy < s; ++sy) {
        for (int sx = 0; sx < s; ++sx) {
          const double u = x + (sx + 0.5) / s, v = y + (sy + 0.5) / s;
          const Vec3 dir_cam((u - k.cx) / k.fx, -(v - k.cy) / k.fy, -1.0);
          const Ray ray{origin, (rot * dir_cam).normalized()};
          const Hit h = intersect_scene(ray, 0.0, kInf, false);
          Vec3 c;
          double t_hit = h.t;
          if (h.object != Object::kNone) {
            c = shade(ray, h);
          } else if (surround > 0) {
            t_hit = surround_distance(ray.o, ray.d, surround);
            c = surround_colour((ray.o + t_hit * ray.d).normalized());
          } else {
            continue;
          }
          sum += Vec3(linear_to_srgb(c.x()), linear_to_srgb(c.y()), linear_to_srgb(c.z()));
          t_sum += t_hit;
          ++hits;
        }
      }
      float* px = rgba->pixel(x, y);
      if (hits > 0) {
        const Vec3 mean = sum / hits;
        px[0] = float(mean.x());
        px[1] = float(mean.y());
        px[2] = float(mean.z());
        px[3] = float(hits * inv_n);
      } else {
        px[0] = px[1] = px[2] = px[3] = 0.0f;
      }
      if (depth)
        (*depth)[size_t(y) * k.width + x] = hits > 0 ? float(t_sum / hits) : std::numeric_limits<float>::infinity();
    }
  }
}

void check_supersample(int supersample) {
  if (supersample < 1 || supersample > 16)
    throw_error("builtin:default", "supersample",
                "expected 1 to 16 subsamples per pixel axis, got " + std::to_string(supersample));
}

void prepare_outputs(const Intrinsics& k, ImageF* rgba, std::vector<float>* depth) {
  *rgba = ImageF(k.width, k.height, 4);
  if (depth) depth->assign(size_t(k.width) * k.height, std::numeric_limits<float>::infinity());
}

Intrinsics builtin_intrinsics(int size) {
  Intrinsics k;
  k.width = k.height = size;
  k.fx = k.fy = focal_from_fov(kBuiltinCameraAngleX, size);
  k.cx = k.cy = 0.5 * size;
  return k;
}

}  // namespace

Pose builtin_look_at(const Eigen::Vector3d& eye, const Eigen::Vector3d& target) {
  const Vec3 f = (target - eye).normalized();
  Vec3 right = f.cross(Vec3(0, 0, 1));
  if (right.norm() < 1e-9) right = f.cross(Vec3(0, 1, 0));  // looking straight up or down
  right.normalize();
  const Vec3 up = right.cross(f);
  Pose c2w;
  c2w.col(0) = right;
  c2w.col(1) = up;
  c2w.col(2) = -f;
  c2w.col(3) = eye;
  return c2w;
}

BuiltinSphere builtin_glossy_sphere() {
  return {kSphereCentre, kSphereRadius};
}

Eigen::Vector3d builtin_key_light_direction() {
  return kLights[0].dir;
}

BuiltinHit trace_builtin_ray(const Eigen::Vector3d& origin, const Eigen::Vector3d& direction) {
  BuiltinHit out;
  const Ray ray{origin, direction.normalized()};
  const Hit h = intersect_scene(ray, 0.0, kInf, false);
  if (h.object == Object::kNone) return out;
  out.hit = true;
  out.t = h.t;
  out.point = ray.o + h.t * ray.d;
  out.normal = h.n.dot(ray.d) > 0 ? Vec3(-h.n) : h.n;
  const Vec3 c = shade(ray, h);
  out.rgb = Eigen::Vector3f(linear_to_srgb(c.x()), linear_to_srgb(c.y()), linear_to_srgb(c.z()));
  return out;
}

void check_surround(double surround) {
  if (!(surround == 0 || (surround >= kBuiltinCameraRadius + 1 && surround <= 1e6)))
    throw_error("builtin:default", "surround",
                strprintf("expected 0 (none) or a radius of %g to 1e6 (beyond the cameras at %g), got %g",
                          kBuiltinCameraRadius + 1, kBuiltinCameraRadius, surround));
}

void render_builtin_view(const Intrinsics& intrinsics, const Pose& c2w, ImageF* rgba, std::vector<float>* depth,
                         int supersample, double surround) {
  check_pinhole(intrinsics);
  check_supersample(supersample);
  check_surround(surround);
  prepare_outputs(intrinsics, rgba, depth);
  ThreadPool::global().parallel_for(intrinsics.height, [&](int64_t b, int64_t e, int) {
    render_rows(intrinsics, c2w, supersample, int(b), int(e), rgba, depth, surround);
  });
}

Dataset make_builtin_scene(const BuiltinSceneOptions& opt) {
  if (opt.size < 1 || opt.size > 8192)
    throw_error("builtin:default", "size",
                "expected an image size of 1 to 8192 pixels, got " + std::to_string(opt.size));
  if (opt.train_views < 1)
    throw_error("builtin:default", "views", "expected at least one train view, got " + std::to_string(opt.train_views));
  if (opt.test_views < 0)
    throw_error("builtin:default", "test_views",
                "expected zero or more test views, got " + std::to_string(opt.test_views));
  check_supersample(opt.supersample);
  check_surround(opt.surround);

  Dataset ds;
  ds.source = "builtin:default";
  ds.aabb = Eigen::AlignedBox3d(Vec3::Constant(-1.5), Vec3::Constant(1.5));
  ds.near = 0.0;
  const Intrinsics k = builtin_intrinsics(opt.size);

  // Train: Fibonacci spiral over the upper hemisphere (even coverage, no repeated direction).
  const double golden = std::numbers::pi * (3.0 - std::sqrt(5.0));
  for (int i = 0; i < opt.train_views; ++i) {
    const double z = (i + 0.5) / opt.train_views, rxy = std::sqrt(1 - z * z), phi = i * golden;
    View v;
    v.name = "train/r_" + std::to_string(i);
    v.intrinsics = k;
    v.c2w = builtin_look_at(kBuiltinCameraRadius * Vec3(rxy * std::cos(phi), rxy * std::sin(phi), z), Vec3::Zero());
    ds.train.push_back(std::move(v));
  }
  // Test: an orbit whose elevation waves between 15 and 35 degrees: novel directions between and
  // beside the train spiral's, in the order a turntable video would show them.
  for (int i = 0; i < opt.test_views; ++i) {
    const double az = 2 * std::numbers::pi * (i + 0.5) / opt.test_views + 0.3;
    const double el =
        (25.0 + 10.0 * std::sin(4 * std::numbers::pi * i / std::max(1, opt.test_views))) * std::numbers::pi / 180;
    View v;
    v.name = "test/r_" + std::to_string(i);
    v.intrinsics = k;
    v.c2w = builtin_look_at(
        kBuiltinCameraRadius * Vec3(std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el)),
        Vec3::Zero());
    ds.test.push_back(std::move(v));
  }

  // One view per task keeps both cores busy regardless of how much of each image is empty.
  std::vector<View*> all;
  for (View& v : ds.train) all.push_back(&v);
  for (View& v : ds.test) all.push_back(&v);
  ThreadPool::global().parallel_for(int64_t(all.size()), [&](int64_t b, int64_t e, int) {
    ImageF rgba;
    for (int64_t i = b; i < e; ++i) {
      View& v = *all[i];
      prepare_outputs(v.intrinsics, &rgba, &v.depth);
      render_rows(v.intrinsics, v.c2w, opt.supersample, 0, v.height(), &rgba, &v.depth, opt.surround);
      v.image_u8 = to_u8(rgba);
      if (opt.surround > 0) {
        // Opaque everywhere: RGB, as a photo.
        ImageU8 rgb(v.width(), v.height(), 3);
        for (size_t p = 0; p < size_t(v.width()) * size_t(v.height()); ++p)
          for (int c = 0; c < 3; ++c) rgb.data[p * 3 + c] = v.image_u8.data[p * 4 + c];
        v.image_u8 = std::move(rgb);
      }
    }
  });
  return ds;
}

}  // namespace pleno
