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

#include "core/module.h"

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
