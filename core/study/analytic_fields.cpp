#include "core/study/analytic_fields.h"

#include <algorithm>
#include <cmath>
#include <utility>

namespace pleno {

namespace {

struct Interval {
  double a, b;
};

// Slab test in double over a closed box; returns false when the intersection is empty.
bool clip_box(const Eigen::Vector3d& o, const Eigen::Vector3d& d, const Eigen::AlignedBox3d& box, double* tn,
              double* tf) {
  double a = *tn, b = *tf;
  for (int k = 0; k < 3; ++k) {
    if (d[k] == 0.0) {
      if (o[k] < box.min()[k] || o[k] > box.max()[k]) return false;
      continue;
    }
    double t0 = (box.min()[k] - o[k]) / d[k], t1 = (box.max()[k] - o[k]) / d[k];
    if (t0 > t1) std::swap(t0, t1);
    a = std::max(a, t0);
    b = std::min(b, t1);
  }
  *tn = a;
  *tf = b;
  return a < b;
}

// (1 - e^-x (1 + x)) / x, stable for small x (x = sigma L >= 0).
double h_term(double x) {
  if (x < 1e-4) return x * (0.5 - x * (1.0 / 3.0 - x * 0.125));
  return (-std::expm1(-x) - x * std::exp(-x)) / x;
}

// Piecewise-constant density along the ray with affine colour: closed-form compositing.
void composite_constant_intervals(const std::vector<std::pair<Interval, double>>& pieces, const Eigen::Vector3d& o,
                                  const Eigen::Vector3d& d, const AffineColour& col, const Eigen::Vector3d& bg,
                                  Eigen::Vector3d* rgb, double* opacity) {
  // Along the ray c(t) = alpha + beta t.
  const Eigen::Vector3d alpha = col.c0 + col.G * o;
  const Eigen::Vector3d beta = col.G * d;
  double S = 0;  // optical depth so far
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  for (const auto& [iv, s] : pieces) {
    const double L = iv.b - iv.a;
    if (!(L > 0) || !(s > 0)) continue;
    const double x = s * L;
    const double T = std::exp(-S);
    // T * int_0^L s e^{-s u} (alpha + beta (a + u)) du
    c += T * ((alpha + beta * iv.a) * -std::expm1(-x) + beta * (L * h_term(x)));
    S += x;
  }
  *opacity = -std::expm1(-S);
  *rgb = c + std::exp(-S) * bg;
}

class BoxField final : public AnalyticField {
 public:
  BoxField(std::string name, const Eigen::AlignedBox3d& scene, const Eigen::AlignedBox3d& object, double sigma,
           const AffineColour& colour, const Eigen::AlignedBox3d& interest)
      : m_name(std::move(name)),
        m_scene(scene),
        m_object(object),
        m_sigma(sigma),
        m_colour(colour),
        m_interest(interest) {}
  std::string name() const override { return m_name; }
  Eigen::AlignedBox3f bounds() const override { return m_scene.cast<float>(); }
  Eigen::AlignedBox3f interest() const override { return m_interest.cast<float>(); }
  float density(const Eigen::Vector3f& p) const override {
    return m_object.contains(p.cast<double>()) ? float(m_sigma) : 0.0f;
  }
  Eigen::Vector3f colour(const Eigen::Vector3f& p) const override {
    return (m_colour.c0 + m_colour.G * p.cast<double>()).cast<float>();
  }
  bool occupies(const Eigen::AlignedBox3f& cell) const override { return m_object.intersects(cell.cast<double>()); }
  void exact(const Eigen::Vector3d& o, const Eigen::Vector3d& d, double tn, double tf, const Eigen::Vector3d& bg,
             Eigen::Vector3d* rgb, double* opacity) const override {
    std::vector<std::pair<Interval, double>> pieces;
    double a = tn, b = tf;
    if (clip_box(o, d, m_object, &a, &b)) pieces.push_back({{a, b}, m_sigma});
    composite_constant_intervals(pieces, o, d, m_colour, bg, rgb, opacity);
  }

 private:
  std::string m_name;
  Eigen::AlignedBox3d m_scene, m_object;
  double m_sigma;
  AffineColour m_colour;
  Eigen::AlignedBox3d m_interest;
};

// Entry/exit of the ray with a sphere about the origin; false on a miss.
bool sphere_hits(const Eigen::Vector3d& o, const Eigen::Vector3d& d, double r, double* t0, double* t1) {
  const double b = o.dot(d);
  // Closest approach squared, computed without the b^2 - c cancellation.
  const Eigen::Vector3d q = o - b * d;
  const double disc = r * r - q.squaredNorm();
  if (!(disc > 0)) return false;
  const double h = std::sqrt(disc);
  *t0 = -b - h;
  *t1 = -b + h;
  return true;
}

class ShellField final : public AnalyticField {
 public:
  ShellField(std::string name, const Eigen::AlignedBox3d& scene, double r_in, double r_out, double sigma,
             const AffineColour& colour)
      : m_name(std::move(name)), m_scene(scene), m_r_in(r_in), m_r_out(r_out), m_sigma(sigma), m_colour(colour) {}
  std::string name() const override { return m_name; }
  Eigen::AlignedBox3f bounds() const override { return m_scene.cast<float>(); }
  Eigen::AlignedBox3f interest() const override {
    const float r = float(m_r_out * 1.1);
    return Eigen::AlignedBox3f(Eigen::Vector3f::Constant(-r), Eigen::Vector3f::Constant(r));
  }
  float density(const Eigen::Vector3f& p) const override {
    const double r = p.cast<double>().norm();
    return (r >= m_r_in && r <= m_r_out) ? float(m_sigma) : 0.0f;
  }
  Eigen::Vector3f colour(const Eigen::Vector3f& p) const override {
    return (m_colour.c0 + m_colour.G * p.cast<double>()).cast<float>();
  }
  bool occupies(const Eigen::AlignedBox3f& cell) const override {
    // The cell's nearest and farthest points from the centre bracket the radii it holds.
    const Eigen::AlignedBox3d c = cell.cast<double>();
    const double near = c.exteriorDistance(Eigen::Vector3d::Zero());
    Eigen::Vector3d far;
    for (int a = 0; a < 3; ++a) far[a] = std::max(std::abs(c.min()[a]), std::abs(c.max()[a]));
    return near <= m_r_out && far.norm() >= m_r_in;
  }
  void exact(const Eigen::Vector3d& o, const Eigen::Vector3d& d, double tn, double tf, const Eigen::Vector3d& bg,
             Eigen::Vector3d* rgb, double* opacity) const override {
    std::vector<std::pair<Interval, double>> pieces;
    double p0, p1, q0, q1;
    auto add = [&](double a, double b) {
      a = std::max(a, tn);
      b = std::min(b, tf);
      if (a < b) pieces.push_back({{a, b}, m_sigma});
    };
    if (sphere_hits(o, d, m_r_out, &p0, &p1)) {
      if (sphere_hits(o, d, m_r_in, &q0, &q1)) {
        add(p0, q0);
        add(q1, p1);
      } else {
        add(p0, p1);
      }
    }
    composite_constant_intervals(pieces, o, d, m_colour, bg, rgb, opacity);
  }

 private:
  std::string m_name;
  Eigen::AlignedBox3d m_scene;
  double m_r_in, m_r_out, m_sigma;
  AffineColour m_colour;
};

// erf(x1) - erf(x0) without cancellation in the tails.
double erf_diff(double x0, double x1) {
  if (x0 > 0 && x1 > 0) return std::erfc(x0) - std::erfc(x1);
  if (x0 < 0 && x1 < 0) return std::erfc(-x1) - std::erfc(-x0);
  return std::erf(x1) - std::erf(x0);
}

class GaussianField final : public AnalyticField {
 public:
  GaussianField(std::string name, const Eigen::AlignedBox3d& scene, const Eigen::Vector3d& centre, double s,
                double amplitude, const Eigen::Vector3d& colour)
      : m_name(std::move(name)), m_scene(scene), m_centre(centre), m_s(s), m_amp(amplitude), m_colour(colour) {}
  std::string name() const override { return m_name; }
  Eigen::AlignedBox3f bounds() const override { return m_scene.cast<float>(); }
  Eigen::AlignedBox3f interest() const override {
    const Eigen::Vector3f c = m_centre.cast<float>(), e = Eigen::Vector3f::Constant(float(3 * m_s));
    return Eigen::AlignedBox3f(c - e, c + e);
  }
  float density(const Eigen::Vector3f& p) const override {
    return float(m_amp * std::exp(-(p.cast<double>() - m_centre).squaredNorm() / (2 * m_s * m_s)));
  }
  Eigen::Vector3f colour(const Eigen::Vector3f&) const override { return m_colour.cast<float>(); }
  bool occupies(const Eigen::AlignedBox3f& cell) const override {
    return cell.cast<double>().squaredExteriorDistance(m_centre) < 36.0 * m_s * m_s;  // sigma > A e^-18
  }
  void exact(const Eigen::Vector3d& o, const Eigen::Vector3d& d, double tn, double tf, const Eigen::Vector3d& bg,
             Eigen::Vector3d* rgb, double* opacity) const override {
    const Eigen::Vector3d oc = o - m_centre;
    const double tc = -oc.dot(d);                   // closest approach
    const double b2 = (oc + tc * d).squaredNorm();  // squared miss distance
    const double peak = m_amp * std::exp(-b2 / (2 * m_s * m_s));
    const double k = 1.0 / (std::sqrt(2.0) * m_s);
    const double tau = tf > tn ? peak * m_s * std::sqrt(M_PI / 2) * erf_diff((tn - tc) * k, (tf - tc) * k) : 0.0;
    *opacity = -std::expm1(-tau);
    *rgb = *opacity * m_colour + std::exp(-tau) * bg;
  }

 private:
  std::string m_name;
  Eigen::AlignedBox3d m_scene;
  Eigen::Vector3d m_centre;
  double m_s, m_amp;
  Eigen::Vector3d m_colour;
};

}  // namespace

std::unique_ptr<AnalyticField> make_box_field(const std::string& name, const Eigen::AlignedBox3d& scene,
                                              const Eigen::AlignedBox3d& object, double sigma,
                                              const AffineColour& colour, const Eigen::AlignedBox3d& interest) {
  return std::make_unique<BoxField>(name, scene, object, sigma, colour, interest);
}

std::unique_ptr<AnalyticField> make_shell_field(const std::string& name, const Eigen::AlignedBox3d& scene,
                                                double r_inner, double r_outer, double sigma,
                                                const AffineColour& colour) {
  return std::make_unique<ShellField>(name, scene, r_inner, r_outer, sigma, colour);
}

std::unique_ptr<AnalyticField> make_gaussian_field(const std::string& name, const Eigen::AlignedBox3d& scene,
                                                   const Eigen::Vector3d& centre, double s, double amplitude,
                                                   const Eigen::Vector3d& colour) {
  return std::make_unique<GaussianField>(name, scene, centre, s, amplitude, colour);
}

std::vector<std::unique_ptr<AnalyticField>> quadrature_study_fields() {
  const Eigen::AlignedBox3d unit(Eigen::Vector3d::Constant(-1), Eigen::Vector3d::Constant(1));
  AffineColour varying;
  varying.c0 = Eigen::Vector3d(0.5, 0.5, 0.5);
  varying.G = 0.4 * Eigen::Matrix3d::Identity();
  std::vector<std::unique_ptr<AnalyticField>> f;
  // Slab |z| < 0.5 across the whole box, tau = 2 at normal incidence.
  f.push_back(
      make_box_field("slab", unit, Eigen::AlignedBox3d(Eigen::Vector3d(-2, -2, -0.5), Eigen::Vector3d(2, 2, 0.5)), 2.0,
                     varying, Eigen::AlignedBox3d(Eigen::Vector3d::Constant(-0.8), Eigen::Vector3d::Constant(0.8))));
  // Gaussian blob: peak optical depth through the centre A s sqrt(2 pi) ~ 10.
  f.push_back(
      make_gaussian_field("gaussian", unit, Eigen::Vector3d::Zero(), 0.2, 20.0, Eigen::Vector3d(0.9, 0.4, 0.1)));
  // Thin stiff shell: 1 cm thick at sigma = 1e4, tau = 100 at normal incidence.
  f.push_back(make_shell_field("shell", unit, 0.6, 0.61, 1e4, varying));
  // A 8 cm cube (tau = 4.8 across) in a 4 m box.
  const Eigen::AlignedBox3d big(Eigen::Vector3d::Constant(-2), Eigen::Vector3d::Constant(2));
  const Eigen::Vector3d c(0.3, -0.2, 0.1);
  f.push_back(make_box_field(
      "small_object", big,
      Eigen::AlignedBox3d(c - Eigen::Vector3d::Constant(0.04), c + Eigen::Vector3d::Constant(0.04)), 60.0, varying,
      Eigen::AlignedBox3d(c - Eigen::Vector3d::Constant(0.12), c + Eigen::Vector3d::Constant(0.12))));
  return f;
}

}  // namespace pleno
