#pragma once
// Analytic radiance fields with closed-form ray integrals: the ground truth of the quadrature
// study and of the renderer's closed-form tests. Densities are 1 / world unit, colours linear
// RGB. exact() integrates the emission-absorption model in double:
//   C = int_tn^tf T(t) sigma(t) c(t) dt + T(tf) bg,   T(t) = exp(-int_tn^t sigma),  O = 1 - T(tf).
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <memory>
#include <string>
#include <vector>

namespace pleno {

class AnalyticField {
 public:
  virtual ~AnalyticField() = default;
  virtual std::string name() const = 0;
  // The scene box rays are clipped to (world space).
  virtual Eigen::AlignedBox3f bounds() const = 0;
  // Where study rays aim, so that most of them meet the interesting part.
  virtual Eigen::AlignedBox3f interest() const = 0;
  virtual float density(const Eigen::Vector3f& p) const = 0;
  virtual Eigen::Vector3f colour(const Eigen::Vector3f& p) const = 0;
  // Whether the exact support (for the Gaussian the ball where sigma > A e^-18) meets the closed
  // box `cell`: marks the exact occupancy grid, the best a grid of that resolution can do.
  virtual bool occupies(const Eigen::AlignedBox3f& cell) const = 0;
  // Closed form over [tn, tf] of the ray o + t d (d unit length), on background bg.
  virtual void exact(const Eigen::Vector3d& o, const Eigen::Vector3d& d, double tn, double tf,
                     const Eigen::Vector3d& bg, Eigen::Vector3d* rgb, double* opacity) const = 0;
};

// Colour c(p) = c0 + G p (affine, so its integral against a constant density has a closed form).
struct AffineColour {
  Eigen::Vector3d c0{0.5, 0.5, 0.5};
  Eigen::Matrix3d G = Eigen::Matrix3d::Zero();
};

// Constant density `sigma` inside `object` (an axis-aligned box: a slab when it spans the scene
// box in two axes, a cube, a small object), zero elsewhere in `scene`.
std::unique_ptr<AnalyticField> make_box_field(const std::string& name, const Eigen::AlignedBox3d& scene,
                                              const Eigen::AlignedBox3d& object, double sigma,
                                              const AffineColour& colour, const Eigen::AlignedBox3d& interest);
// Spherical shell radius in [r_inner, r_outer] about the origin with constant density.
std::unique_ptr<AnalyticField> make_shell_field(const std::string& name, const Eigen::AlignedBox3d& scene,
                                                double r_inner, double r_outer, double sigma,
                                                const AffineColour& colour);
// sigma(p) = amplitude exp(-|p - centre|^2 / (2 s^2)), constant colour.
std::unique_ptr<AnalyticField> make_gaussian_field(const std::string& name, const Eigen::AlignedBox3d& scene,
                                                   const Eigen::Vector3d& centre, double s, double amplitude,
                                                   const Eigen::Vector3d& colour);

// The study's four fields: constant slab, Gaussian blob, thin stiff shell (sigma 1e4), small
// object in a large empty box.
std::vector<std::unique_ptr<AnalyticField>> quadrature_study_fields();

}  // namespace pleno
