// One finite-difference gradient check over every module configuration the project registers
// (registered_module_configs()). For each:
//  1. the fp32 forward matches the double-precision scalar reference;
//  2. the fp32 backward (d params, d inputs) matches central differences of the double reference
//     of L = sum(g * y) for random g.
// Tolerances: forward |y - y_ref| <= 1e-4 * (1 + |y_ref|); gradients
// |g - g_fd| <= 2e-3 * (1 + |g_fd|) on a random subset of parameters, + a 2e-3 relative check on the
// whole-vector norm of the difference.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include "core/nerf/field.h"
#include "core/nn/module.h"

namespace pleno {
namespace {

struct Case {
  nlohmann::json config;
};

std::string case_name(const ::testing::TestParamInfo<nlohmann::json>& info) {
  std::string s = info.param.value("type", std::string("module")) + "_" + std::to_string(info.index);
  for (char& c : s)
    if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
  return s;
}

class GradientCheck : public ::testing::TestWithParam<nlohmann::json> {};

double loss_ref(const Module& m, const std::vector<double>& x, int64_t n, const std::vector<double>& p,
                const std::vector<double>& g) {
  std::vector<double> y(size_t(n) * m.n_outputs());
  m.forward_reference(x.data(), n, p.data(), y.data());
  double l = 0;
  for (size_t i = 0; i < y.size(); ++i) l += g[i] * y[i];
  return l;
}

TEST_P(GradientCheck, ForwardMatchesReferenceAndBackwardMatchesFiniteDifferences) {
  const nlohmann::json& cfg = GetParam();
  SCOPED_TRACE(cfg.dump());
  std::unique_ptr<Module> m = make_module(cfg);
  ASSERT_TRUE(m);
  const int64_t n = 37;  // not a multiple of any SIMD width: exercises tails
  const int ni = m->n_inputs(), no = m->n_outputs();
  const size_t np = m->n_params();

  std::vector<float> pf(np);
  m->init_params(pf.data(), 1234);
  std::mt19937_64 rng(99);
  std::normal_distribution<float> noise(0.0f, 1.0f);
  // Perturb so that zero-initialised parameters (e.g. hash tables) get exercised too.
  for (auto& v : pf) v += 0.05f * noise(rng);
  std::vector<double> pd(pf.begin(), pf.end());

  std::vector<double> xd(size_t(n) * ni);
  m->random_inputs(xd.data(), n, 7);
  std::vector<float> xf(xd.begin(), xd.end());
  for (size_t i = 0; i < xd.size(); ++i) xd[i] = xf[i];  // both paths see identical inputs

  std::vector<float> yf(size_t(n) * no);
  auto ctx = m->forward(xf.data(), n, pf.data(), yf.data(), true);
  std::vector<double> yd(size_t(n) * no);
  m->forward_reference(xd.data(), n, pd.data(), yd.data());
  for (size_t i = 0; i < yd.size(); ++i) {
    ASSERT_TRUE(std::isfinite(yf[i])) << "output " << i;
    ASSERT_NEAR(yf[i], yd[i], 1e-4 * (1 + std::abs(yd[i]))) << "output " << i;
  }

  std::vector<double> g(yd.size());
  for (auto& v : g) v = noise(rng);
  std::vector<float> gf(g.begin(), g.end());
  for (size_t i = 0; i < g.size(); ++i) g[i] = gf[i];
  std::vector<float> dp(np, 0.0f), dx(size_t(n) * ni, 0.0f);
  m->backward(ctx.get(), xf.data(), n, pf.data(), gf.data(), dp.data(),
              m->supports_input_gradient() ? dx.data() : nullptr);

  // Parameters: all of them when few, else a random subset plus every parameter with a
  // non-zero analytic gradient up to a cap.
  std::vector<size_t> idx;
  if (np <= 400) {
    for (size_t i = 0; i < np; ++i) idx.push_back(i);
  } else {
    std::uniform_int_distribution<size_t> pick(0, np - 1);
    for (int k = 0; k < 200; ++k) idx.push_back(pick(rng));
    for (size_t i = 0; i < np && idx.size() < 600; ++i)
      if (dp[i] != 0.0f && (i % 7 == 0)) idx.push_back(i);
  }
  double err2 = 0, ref2 = 0;
  for (size_t i : idx) {
    const double h = 1e-6 * std::max(1.0, std::abs(pd[i]));
    std::vector<double> pp = pd;
    pp[i] = pd[i] + h;
    const double lp = loss_ref(*m, xd, n, pp, g);
    pp[i] = pd[i] - h;
    const double lm = loss_ref(*m, xd, n, pp, g);
    const double fd = (lp - lm) / (2 * h);
    ASSERT_TRUE(std::isfinite(dp[i]));
    EXPECT_NEAR(dp[i], fd, 2e-3 * (1 + std::abs(fd))) << "param " << i;
    err2 += (dp[i] - fd) * (dp[i] - fd);
    ref2 += fd * fd;
  }
  EXPECT_LE(std::sqrt(err2), 2e-3 * (1 + std::sqrt(ref2)));

  if (m->supports_input_gradient()) {
    for (size_t i = 0; i < xd.size(); ++i) {
      const double h = 1e-6;
      std::vector<double> xp = xd;
      xp[i] = xd[i] + h;
      const double lp = loss_ref(*m, xp, n, pd, g);
      xp[i] = xd[i] - h;
      const double lm = loss_ref(*m, xp, n, pd, g);
      const double fd = (lp - lm) / (2 * h);
      ASSERT_TRUE(std::isfinite(dx[i]));
      EXPECT_NEAR(dx[i], fd, 2e-3 * (1 + std::abs(fd))) << "input " << i;
    }
  }
}

std::vector<nlohmann::json> configs_or_placeholder() {
  std::vector<nlohmann::json> c = registered_module_configs();
  return c;
}

INSTANTIATE_TEST_SUITE_P(Registered, GradientCheck, ::testing::ValuesIn(configs_or_placeholder()), case_name);
GTEST_ALLOW_UNINSTANTIATED_PARAMETERIZED_TEST(GradientCheck);

// The same check one level up, over every registered field configuration (small widths): the
// fields' fp32 forward against their double reference, and their backward (sigma and rgb
// gradients through every module and the glue between them: skips, heads, activations) against
// central differences of L = sum(g_sigma sigma + g_rgb . rgb).
class FieldGradientCheck : public ::testing::TestWithParam<nlohmann::json> {};

std::string field_case_name(const ::testing::TestParamInfo<nlohmann::json>& info) {
  return info.param.value("type", std::string("field")) + "_" + std::to_string(info.index);
}

double field_loss_ref(const Field& f, const std::vector<double>& pos, const std::vector<double>& dir,
                      const SampleConditioning* cond, int64_t n, const std::vector<double>& p,
                      const std::vector<double>& gs, const std::vector<double>& gc) {
  std::vector<double> sigma(static_cast<size_t>(n)), rgb(size_t(n) * 3);
  f.forward_reference(pos.data(), dir.data(), cond, n, p.data(), sigma.data(), rgb.data());
  double l = 0;
  for (int64_t i = 0; i < n; ++i) l += gs[size_t(i)] * sigma[size_t(i)];
  for (size_t i = 0; i < rgb.size(); ++i) l += gc[i] * rgb[i];
  return l;
}

// Fields with per-sample conditioning (the appearance embedding) are checked twice: with each
// sample's training image given (training) and without (the mean embedding of novel views).
void check_field_gradients(const nlohmann::json& cfg, bool with_images) {
  SCOPED_TRACE(cfg.dump());
  SCOPED_TRACE(with_images ? "per-image conditioning" : "neutral conditioning");
  std::unique_ptr<Field> f = make_field(cfg);
  const int64_t n = 37;
  const size_t np = f->n_params();
  std::vector<float> pf(np);
  f->init_params(pf.data(), 4321);
  std::mt19937_64 rng(5);
  std::normal_distribution<float> noise(0.0f, 1.0f);
  std::uniform_real_distribution<float> u01(0.0f, 1.0f);
  for (auto& v : pf) v += 0.05f * noise(rng);
  std::vector<float> posf(size_t(n) * 3), dirf(size_t(n) * 3);
  for (auto& v : posf) v = u01(rng);
  for (int64_t i = 0; i < n; ++i) {
    float d[3] = {noise(rng), noise(rng), noise(rng)};
    const float len = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
    for (int a = 0; a < 3; ++a) dirf[size_t(i) * 3 + a] = d[a] / len;
  }
  const std::vector<double> pd(pf.begin(), pf.end()), posd(posf.begin(), posf.end()), dird(dirf.begin(), dirf.end());

  std::vector<int32_t> images(static_cast<size_t>(n));
  const int n_images = std::max(1, f->conditioning().n_images);
  for (int64_t i = 0; i < n; ++i) images[size_t(i)] = int32_t((i * 7 + 1) % n_images);  // every image, unevenly
  SampleConditioning cond;
  cond.image = images.data();
  const SampleConditioning* c = with_images ? &cond : nullptr;

  std::vector<float> sigma(static_cast<size_t>(n)), rgb(size_t(n) * 3);
  auto ctx = with_images ? f->forward_encoded(nullptr, nullptr, posf.data(), dirf.data(), c, n, pf.data(), sigma.data(),
                                              rgb.data(), true)
                         : f->forward(posf.data(), dirf.data(), n, pf.data(), sigma.data(), rgb.data(), true);
  std::vector<double> sigma_ref(static_cast<size_t>(n)), rgb_ref(size_t(n) * 3);
  f->forward_reference(posd.data(), dird.data(), c, n, pd.data(), sigma_ref.data(), rgb_ref.data());
  for (int64_t i = 0; i < n; ++i)
    ASSERT_NEAR(sigma[size_t(i)], sigma_ref[size_t(i)], 1e-4 * (1 + std::abs(sigma_ref[size_t(i)]))) << i;
  for (size_t i = 0; i < rgb.size(); ++i) ASSERT_NEAR(rgb[i], rgb_ref[i], 1e-4 * (1 + std::abs(rgb_ref[i]))) << i;

  std::vector<double> gs(static_cast<size_t>(n)), gc(size_t(n) * 3);
  for (auto& v : gs) v = double(noise(rng));
  for (auto& v : gc) v = double(noise(rng));
  const std::vector<float> gsf(gs.begin(), gs.end()), gcf(gc.begin(), gc.end());
  std::vector<float> dp(np, 0.0f);
  f->backward(ctx.get(), posf.data(), dirf.data(), n, pf.data(), gsf.data(), gcf.data(), dp.data());

  // Every group gets checked: a random subset of each parameter group. Dense groups (MLP
  // weights) must mostly influence the loss, or the check would pass vacuously.
  std::vector<std::pair<size_t, bool>> idx;
  for (const ParamGroup& g : f->param_groups()) {
    std::uniform_int_distribution<size_t> pick(g.offset, g.offset + g.size - 1);
    for (int k = 0; k < 40; ++k) idx.emplace_back(pick(rng), g.sparse);
  }
  double err2 = 0, ref2 = 0, dense = 0, dense_nonzero = 0;
  for (auto [i, sparse] : idx) {
    const double h = 1e-6 * std::max(1.0, std::abs(pd[i]));
    std::vector<double> pp = pd;
    pp[i] = pd[i] + h;
    const double lp = field_loss_ref(*f, posd, dird, c, n, pp, gs, gc);
    pp[i] = pd[i] - h;
    const double lm = field_loss_ref(*f, posd, dird, c, n, pp, gs, gc);
    const double fd = (lp - lm) / (2 * h);
    ASSERT_TRUE(std::isfinite(dp[i]));
    EXPECT_NEAR(dp[i], fd, 2e-3 * (1 + std::abs(fd))) << "param " << i;
    err2 += (dp[i] - fd) * (dp[i] - fd);
    ref2 += fd * fd;
    dense += !sparse;
    dense_nonzero += !sparse && fd != 0.0;
  }
  EXPECT_LE(std::sqrt(err2), 2e-3 * (1 + std::sqrt(ref2)));
  EXPECT_GT(dense_nonzero, 0.5 * dense) << "most sampled MLP weights should influence the loss";
}

TEST_P(FieldGradientCheck, ForwardMatchesReferenceAndBackwardMatchesFiniteDifferences) {
  check_field_gradients(GetParam(), false);
  if (make_field(GetParam())->conditioning().uses_image()) check_field_gradients(GetParam(), true);
}

TEST(FieldGradientCheck, RegistryCoversTheAppearanceEmbedding) {
  int with = 0;
  for (const nlohmann::json& cfg : registered_field_configs()) with += make_field(cfg)->conditioning().uses_image();
  EXPECT_GE(with, 1);
}

INSTANTIATE_TEST_SUITE_P(Registered, FieldGradientCheck, ::testing::ValuesIn(registered_field_configs()),
                         field_case_name);

TEST(ModuleFactory, UnknownTypeNamesTheField) {
  try {
    make_module({{"type", "no_such_module"}});
    FAIL() << "expected an error";
  } catch (const std::exception& e) {
    EXPECT_NE(std::string(e.what()).find("type"), std::string::npos);
  }
}

}  // namespace
}  // namespace pleno
