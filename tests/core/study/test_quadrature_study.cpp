// The analytic fields' closed forms against brute-force double integration, and the quadrature
// study's rows (shape, convergence of uniform sampling, occupancy marching skipping work).
#include <gtest/gtest.h>

#include <cmath>

#include "core/study/analytic_fields.h"
#include "core/study/quadrature_study.h"

namespace pleno {
namespace {

// Midpoint rule in double with many steps: the emission-absorption integral by definition.
void brute_force(const AnalyticField& f, const Eigen::Vector3d& o, const Eigen::Vector3d& d, double tn, double tf,
                 const Eigen::Vector3d& bg, Eigen::Vector3d* rgb, double* opacity) {
  const int n = 400000;
  const double h = (tf - tn) / n;
  double S = 0;
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d p = o + (tn + (i + 0.5) * h) * d;
    const double s = f.density(p.cast<float>());
    const double tau = s * h;
    c += std::exp(-S) * -std::expm1(-tau) * f.colour(p.cast<float>()).cast<double>();
    S += tau;
  }
  *opacity = -std::expm1(-S);
  *rgb = c + std::exp(-S) * bg;
}

TEST(AnalyticFields, ClosedFormsMatchBruteForceIntegration) {
  const Eigen::Vector3d bg(0.2, 0.3, 0.4);
  for (const auto& f : quadrature_study_fields()) {
    SCOPED_TRACE(f->name());
    const Eigen::AlignedBox3d box = f->bounds().cast<double>();
    const Eigen::Vector3d centre = f->interest().center().cast<double>();
    const std::vector<Eigen::Vector3d> dirs = {{1, 0.1, 0.05}, {0.3, -1, 0.2}, {0.2, 0.3, 1}, {-1, -1, 0.7}};
    const std::vector<Eigen::Vector3d> offs = {{0, 0, 0}, {0.01, 0.02, 0}, {0, 0.03, -0.02}, {0.02, -0.01, 0.01}};
    for (size_t k = 0; k < dirs.size(); ++k) {
      const Eigen::Vector3d d = dirs[k].normalized();
      const Eigen::Vector3d o = centre + offs[k] - 5.0 * d;
      // Ray interval through the scene box.
      double tn = 0, tf = 1e30;
      for (int a = 0; a < 3; ++a) {
        double t0 = (box.min()[a] - o[a]) / d[a], t1 = (box.max()[a] - o[a]) / d[a];
        if (t0 > t1) std::swap(t0, t1);
        tn = std::max(tn, t0);
        tf = std::min(tf, t1);
      }
      ASSERT_LT(tn, tf);
      Eigen::Vector3d c_exact, c_bf;
      double o_exact, o_bf;
      f->exact(o, d, tn, tf, bg, &c_exact, &o_exact);
      brute_force(*f, o, d, tn, tf, bg, &c_bf, &o_bf);
      // Brute force has an O(h) boundary error for the discontinuous fields (h ~ 1e-5, sigma up to 1e4).
      const double tol = f->name() == "shell" ? 2e-3 : 2e-5;
      EXPECT_NEAR(o_exact, o_bf, tol) << k;
      for (int c = 0; c < 3; ++c) EXPECT_NEAR(c_exact[c], c_bf[c], tol) << k;
      EXPECT_GT(o_exact, 0.05) << "the test ray should meet the object";
    }
  }
}

TEST(QuadratureStudy, RowsConvergeAndMarchingSkipsEmptySpace) {
  QuadratureStudyOptions o;
  o.n_rays = 48;
  o.min_seconds = 0;
  o.grid_resolution = 24;
  o.grid_samples_per_axis = 3;
  o.fields = {"slab", "small_object"};
  const std::vector<QuadratureRow> rows = run_quadrature_study(o);
  auto find = [&](const std::string& field, const std::string& method, int n) -> const QuadratureRow* {
    for (const auto& r : rows)
      if (r.field == field && r.method == method && r.setting == n) return &r;
    return nullptr;
  };
  for (const char* field : {"slab", "small_object"}) {
    const QuadratureRow* u8 = find(field, "uniform", 8);
    const QuadratureRow* u4096 = find(field, "uniform", 4096);
    ASSERT_TRUE(u8 && u4096) << field;
    EXPECT_GT(u8->colour_mae, 10 * u4096->colour_mae) << field;
    EXPECT_LT(u4096->opacity_mae, 2e-3) << field;
    EXPECT_TRUE(find(field, "hierarchical", 8) && find(field, "march_exact", 64) && find(field, "march_grid", 64));
  }
  // The small object: exact occupancy marching at the finest step spends far fewer samples than
  // uniform sampling at a similar error.
  const QuadratureRow* m = find("small_object", "march_exact", 4096);
  const QuadratureRow* u = find("small_object", "uniform", 4096);
  ASSERT_TRUE(m && u);
  EXPECT_LT(m->samples_per_ray, 0.05 * u->samples_per_ray);
  EXPECT_LT(m->colour_mae, 5 * u->colour_mae + 1e-4);
  for (const auto& r : rows) {
    EXPECT_TRUE(std::isfinite(r.colour_mae) && std::isfinite(r.opacity_mae) && std::isfinite(r.seconds_per_mray));
    EXPECT_GE(r.seconds_per_mray, 0);
  }
  const nlohmann::json j = quadrature_json(rows);
  EXPECT_EQ(j["rows"].size(), rows.size());
  EXPECT_NE(quadrature_markdown(rows).find("| slab | uniform | 8 |"), std::string::npos);
  EXPECT_NE(quadrature_csv(rows).find("field,method,n,"), std::string::npos);
}

}  // namespace
}  // namespace pleno
