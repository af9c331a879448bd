// The fused MLP against its double-precision reference on every compiled-in SIMD path and every
// registered config, tails included; backward against a double-precision analytic backward;
// determinism across runs; config errors. (Finite differences over the registered configs live
// in test_gradients.cpp.)
#include "core/mlp.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <random>

#include "core/error.h"
#include "core/thread_pool.h"

namespace pleno {
namespace {

// Double-precision analytic backward of the same network (independent of the fast kernels):
// returns dL/dparams and dL/dx for L = sum(g * y).
void backward_reference(const Mlp& m, const std::vector<double>& x, int64_t n, const std::vector<double>& p,
                        const std::vector<double>& g, std::vector<double>& dp, std::vector<double>& dx) {
  const int L = m.n_layers();
  dp.assign(p.size(), 0.0);
  dx.assign(x.size(), 0.0);
  for (int64_t q = 0; q < n; ++q) {
    std::vector<std::vector<double>> a(L + 1);
    a[0].assign(x.begin() + q * m.n_inputs(), x.begin() + (q + 1) * m.n_inputs());
    std::vector<double> zlast;
    for (int l = 0; l < L; ++l) {
      const int ni = m.layer_inputs(l), no = m.layer_outputs(l);
      a[l + 1].assign(no, 0.0);
      for (int o = 0; o < no; ++o) {
        double s = 0;
        for (int i = 0; i < ni; ++i) s += p[m.layer_offset(l) + size_t(o) * ni + i] * a[l][i];
        a[l + 1][o] = l + 1 < L ? std::max(s, 0.0) : s;
      }
    }
    // Output activation derivative.
    std::vector<double> d(m.n_outputs());
    for (int o = 0; o < m.n_outputs(); ++o) {
      const double z = a[L][o];
      double dz = 1;
      switch (m.mlp_config().output_activation) {
        case OutputActivation::kNone: dz = 1; break;
        case OutputActivation::kSigmoid: {
          const double s = 1 / (1 + std::exp(-z));
          dz = s * (1 - s);
          break;
        }
        case OutputActivation::kExp: dz = std::exp(std::clamp(z, -15.0, 15.0)); break;
      }
      d[o] = g[q * m.n_outputs() + o] * dz;
    }
    for (int l = L - 1; l >= 0; --l) {
      const int ni = m.layer_inputs(l), no = m.layer_outputs(l);
      std::vector<double> din(ni, 0.0);
      for (int o = 0; o < no; ++o)
        for (int i = 0; i < ni; ++i) {
          dp[m.layer_offset(l) + size_t(o) * ni + i] += d[o] * a[l][i];
          din[i] += d[o] * p[m.layer_offset(l) + size_t(o) * ni + i];
        }
      if (l > 0)
        for (int i = 0; i < ni; ++i) din[i] = a[l][i] > 0 ? din[i] : 0.0;
      d = din;
    }
    for (int i = 0; i < m.n_inputs(); ++i) dx[q * m.n_inputs() + i] = d[i];
  }
}

struct FastRun {
  std::vector<float> y, dp, dx;
};

FastRun run_fast(const Mlp& m, const std::vector<float>& x, int64_t n, const std::vector<float>& p,
             const std::vector<float>& g) {
  FastRun r;
  r.y.assign(size_t(n) * m.n_outputs(), 0.0f);
  r.dp.assign(m.n_params(), 0.0f);
  r.dx.assign(size_t(n) * m.n_inputs(), 0.0f);
  auto ctx = m.forward(x.data(), n, p.data(), r.y.data(), true);
  m.backward(ctx.get(), x.data(), n, p.data(), g.data(), r.dp.data(), r.dx.data());
  return r;
}

double max_rel_err(const std::vector<float>& a, const std::vector<double>& b) {
  double scale = 0, err = 0;
  for (size_t i = 0; i < b.size(); ++i) scale = std::max(scale, std::abs(b[i]));
  for (size_t i = 0; i < b.size(); ++i) err = std::max(err, std::abs(a[i] - b[i]));
  return err / std::max(scale, 1e-30);
}

void check_against_reference(nlohmann::json cfg, SimdPath path, int64_t n) {
  cfg["simd"] = simd_path_name(path);
  SCOPED_TRACE(cfg.dump() + " n=" + std::to_string(n));
  Mlp m(cfg);
  std::vector<float> pf(m.n_params());
  m.init_params(pf.data(), 5);
  std::vector<double> xd(size_t(n) * m.n_inputs());
  m.random_inputs(xd.data(), n, 11);
  std::vector<float> xf(xd.begin(), xd.end());
  std::mt19937 rng(3);
  std::normal_distribution<float> nd;
  std::vector<float> gf(size_t(n) * m.n_outputs());
  for (auto& v : gf) v = nd(rng);
  std::vector<double> pd(pf.begin(), pf.end()), gd(gf.begin(), gf.end()), yd(gf.size()), dpd, dxd;
  m.forward_reference(xd.data(), n, pd.data(), yd.data());
  backward_reference(m, xd, n, pd, gd, dpd, dxd);
  FastRun r = run_fast(m, xf, n, pf, gf);
  for (size_t i = 0; i < yd.size(); ++i) ASSERT_NEAR(r.y[i], yd[i], 1e-4 * (1 + std::abs(yd[i]))) << "y " << i;
  // fp32 sums over n points and up to 256 features: relative to the largest entry.
  EXPECT_LT(max_rel_err(r.dp, dpd), 1e-4);
  EXPECT_LT(max_rel_err(r.dx, dxd), 1e-4);
}

TEST(Mlp, FastPathsMatchReferenceOnRegisteredConfigsWithTails) {
  for (SimdPath path : available_simd_paths())
    for (const auto& cfg : mlp_registered_configs())
      for (int64_t n : {1, 37, 96, 97, 250}) check_against_reference(cfg, path, n);
}

TEST(Mlp, WidthsAndDepthsSweep) {
  for (SimdPath path : available_simd_paths())
    for (int w : {16, 24, 32, 64, 128, 256})
      for (int d : {0, 1, 2, 3}) {
        if (w == 256 && d > 2) continue;
        nlohmann::json cfg = {{"type", "mlp"},          {"n_input_dims", 19},    {"n_output_dims", 3},
                              {"n_neurons", w},         {"n_hidden_layers", d}, {"output_activation", "sigmoid"}};
        check_against_reference(cfg, path, 193);
      }
}

TEST(Mlp, LargeBatchMultiThreadMatchesReference) {
  ThreadPool::set_global_threads(2);
  check_against_reference({{"type", "mlp"}, {"n_input_dims", 32}, {"n_output_dims", 16}, {"n_neurons", 64},
                           {"n_hidden_layers", 1}, {"output_activation", "exp"}},
                          available_simd_paths().front(), 5000);
  ThreadPool::set_global_threads(0);
}

TEST(Mlp, DeterministicForAGivenThreadCount) {
  Mlp m(nlohmann::json{{"type", "mlp"}, {"n_input_dims", 32}, {"n_output_dims", 3}, {"n_neurons", 64},
                       {"n_hidden_layers", 2}, {"output_activation", "sigmoid"}});
  const int64_t n = 4001;
  std::vector<float> p(m.n_params()), x(size_t(n) * 32), g(size_t(n) * 3);
  m.init_params(p.data(), 1);
  std::mt19937 rng(1);
  std::uniform_real_distribution<float> u(-1, 1);
  for (auto& v : x) v = u(rng);
  for (auto& v : g) v = u(rng);
  for (int threads : {1, 2, 3}) {
    ThreadPool::set_global_threads(threads);
    FastRun a = run_fast(m, x, n, p, g), b = run_fast(m, x, n, p, g);
    EXPECT_EQ(0, std::memcmp(a.dp.data(), b.dp.data(), sizeof(float) * a.dp.size())) << threads;
    EXPECT_EQ(0, std::memcmp(a.y.data(), b.y.data(), sizeof(float) * a.y.size())) << threads;
  }
  ThreadPool::set_global_threads(0);
}

TEST(Mlp, InitIsDeterministicAndScaled) {
  Mlp m(nlohmann::json{{"type", "mlp"}, {"n_input_dims", 32}, {"n_output_dims", 16}, {"n_neurons", 64}});
  std::vector<float> a(m.n_params()), b(m.n_params()), c(m.n_params());
  m.init_params(a.data(), 7);
  m.init_params(b.data(), 7);
  m.init_params(c.data(), 8);
  EXPECT_EQ(a, b);
  EXPECT_NE(a, c);
  const float bound = std::sqrt(6.0f / 32);  // Kaiming uniform of the first layer
  double s2 = 0;
  for (int i = 0; i < 32 * 64; ++i) {
    EXPECT_LE(std::abs(a[i]), bound);
    s2 += a[i] * a[i];
  }
  EXPECT_NEAR(s2 / (32 * 64), bound * bound / 3, 0.1 * bound * bound / 3);
}

TEST(Mlp, TruncExpIsFiniteAndClampsItsGradient) {
  // One linear layer with weight 1: z = x.
  Mlp m(nlohmann::json{{"type", "mlp"}, {"n_input_dims", 1}, {"n_output_dims", 1}, {"n_hidden_layers", 0},
                       {"output_activation", "exp"}});
  std::vector<float> p = {1.0f}, x = {100.0f, 20.0f, 0.5f, -30.0f}, y(4), g(4, 1.0f), dp(1, 0.0f), dx(4);
  auto ctx = m.forward(x.data(), 4, p.data(), y.data(), true);
  m.backward(ctx.get(), x.data(), 4, p.data(), g.data(), dp.data(), dx.data());
  EXPECT_TRUE(std::isfinite(y[0]));
  EXPECT_NEAR(y[1], std::exp(20.0f), 1e-5 * std::exp(20.0f));
  EXPECT_NEAR(dx[0], std::exp(15.0f), 1e-5 * std::exp(15.0f));
  EXPECT_NEAR(dx[1], std::exp(15.0f), 1e-5 * std::exp(15.0f));
  EXPECT_NEAR(dx[2], std::exp(0.5f), 1e-6);
  EXPECT_NEAR(dx[3], std::exp(-15.0f), 1e-12);
}

TEST(Mlp, ParamGroupsCoverEveryWeightWithDecay) {
  Mlp m(nlohmann::json{{"type", "mlp"}, {"n_input_dims", 32}, {"n_output_dims", 3}, {"n_hidden_layers", 2}});
  size_t covered = 0;
  for (const auto& g : m.param_groups()) {
    EXPECT_EQ(g.offset, covered);
    EXPECT_TRUE(g.weight_decay);
    EXPECT_FALSE(g.sparse);
    covered += g.size;
  }
  EXPECT_EQ(covered, m.n_params());
  EXPECT_EQ(m.n_params(), size_t(32 * 64 + 64 * 64 + 64 * 3));
}

TEST(Mlp, ConfigRoundTripsAndBadFieldsAreNamed) {
  Mlp m(nlohmann::json{{"type", "mlp"}, {"n_neurons", 32}});
  Mlp again(m.config());
  EXPECT_EQ(again.config(), m.config());
  EXPECT_EQ(m.config()["n_hidden_layers"], 1);
  auto expect_field = [](nlohmann::json cfg, const std::string& field) {
    try {
      Mlp bad(cfg);
      FAIL() << "expected an error for " << cfg.dump();
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(field), std::string::npos) << e.what();
    }
  };
  expect_field({{"type", "mlp"}, {"n_neurons", 0}}, "n_neurons");
  expect_field({{"type", "mlp"}, {"n_hidden_layers", -1}}, "n_hidden_layers");
  expect_field({{"type", "mlp"}, {"output_activation", "tanh"}}, "output_activation");
  expect_field({{"type", "mlp"}, {"activation", "gelu"}}, "activation");
  expect_field({{"type", "mlp"}, {"n_nerons", 3}}, "n_nerons");
  EXPECT_TRUE(make_module({{"type", "mlp"}}));
}

}  // namespace
}  // namespace pleno
