// The fused MLP against its double-precision reference on every compiled-in SIMD path and every
// registered config, tails included; backward against a double-precision analytic backward;
// determinism across runs; config errors. The bf16 path against the same references with
// tolerances derived from bf16's 8-bit mantissa (skipped on CPUs without avx512_bf16). (Finite differences over the registered configs live
// in test_gradients.cpp.)
#include "core/nn/mlp.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <random>

#include "core/util/error.h"
#include "core/study/image_fit.h"
#include "core/nn/mlp_bf16.h"
#include "core/util/thread_pool.h"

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

// ---- precision bf16 -------------------------------------------------------------------------
// bf16 keeps 8 significant bits: rounding to bf16 (nearest even) moves a value by at most 2^-9
// relative; sums accumulate in fp32. Two references:
//  1. bf16_emulated_reference: the same network in double with the roundings the bf16 path
//     makes (input, weights, saved hidden activations, dL/dz between layers; the output z,
//     dL/dx and the weight-gradient sums stay unrounded). What is left is fp32 summation and
//     the odd hidden value whose fp32 sum rounds to the neighbouring bf16 value (one bf16 ulp,
//     2^-8 relative, for that unit): tight tolerances (1e-3 forward, 2e-3 backward, relative to
//     the largest value; measured up to 3.3e-4), so any layout or indexing bug shows.
//  2. the exact double reference: forward within 1e-2 (l2) / 2e-2 (max) of it: a few 2^-9
//     roundings per layer (measured up to 5.2e-3 l2, 6e-3 max through 3 hidden layers). The gradients
//     are further off, and not because of the products:
//     rounding the forward moves pre-activations by ~1e-3 of their scale, which flips the
//     ReLU pattern of units that sit that close to 0, and each flip adds or drops a whole term
//     of dL/dx (measured: gradients 1-9% off in l2 through 1-3 hidden layers while the
//     forward is 0.1-0.2% off; rounding only dL/dz gives 0.2-0.3%). That is noise on the
//     gradient, not bias; the bound is 15% (l2; measured up to 11%) and only checked over >= 64
//     points (a single point with one flipped unit is off by 25%), loose by nature. For the same reason the
//     finite-difference harness (test_gradients.cpp) keeps to fp32: the bf16 network is a
//     different, rounded function, checked here against its emulation instead.

bool bf16_ready() { return bf16_available(); }
#define PLENO_REQUIRE_BF16()                                                                         \
  if (!bf16_ready())                                                                                 \
  GTEST_SKIP() << "this CPU has no avx512_bf16 (or this build has no bf16 kernels): precision bf16 " \
                  "falls back to fp32, nothing to compare"

double bf16_round(double v) { return mlp_bf16::from_bf16(mlp_bf16::to_bf16(float(v))); }

// Forward and backward of L = sum(g * y) in double, with the bf16 path's roundings.
void bf16_emulated_reference(const Mlp& m, const std::vector<float>& x, int64_t n, const std::vector<float>& p,
                             const std::vector<float>& g, std::vector<double>& y, std::vector<double>& dp,
                             std::vector<double>& dx) {
  const int L = m.n_layers(), n_in = m.n_inputs(), n_out = m.n_outputs();
  std::vector<double> w(p.size());
  for (size_t i = 0; i < p.size(); ++i) w[i] = bf16_round(p[i]);
  y.assign(size_t(n) * n_out, 0.0);
  dp.assign(p.size(), 0.0);
  dx.assign(size_t(n) * n_in, 0.0);
  for (int64_t q = 0; q < n; ++q) {
    std::vector<std::vector<double>> a(L + 1);
    for (int i = 0; i < n_in; ++i) a[0].push_back(bf16_round(x[q * n_in + i]));
    for (int l = 0; l < L; ++l) {
      const int ni = m.layer_inputs(l), no = m.layer_outputs(l);
      a[l + 1].assign(no, 0.0);
      for (int o = 0; o < no; ++o) {
        double s = 0;
        for (int i = 0; i < ni; ++i) s += w[m.layer_offset(l) + size_t(o) * ni + i] * a[l][i];
        a[l + 1][o] = l + 1 < L ? bf16_round(std::max(s, 0.0)) : s;
      }
    }
    std::vector<double> d(n_out);
    for (int o = 0; o < n_out; ++o) {
      const double z = a[L][o];
      double v = z, dz = 1;
      switch (m.mlp_config().output_activation) {
        case OutputActivation::kNone: break;
        case OutputActivation::kSigmoid:
          v = 1 / (1 + std::exp(-z));
          dz = v * (1 - v);
          break;
        case OutputActivation::kExp:
          v = std::exp(std::clamp(z, -87.0, 88.0));
          dz = std::exp(std::clamp(z, -15.0, 15.0));
          break;
      }
      y[q * n_out + o] = v;
      d[o] = bf16_round(g[q * n_out + o] * dz);
    }
    for (int l = L - 1; l >= 0; --l) {
      const int ni = m.layer_inputs(l), no = m.layer_outputs(l);
      std::vector<double> din(ni, 0.0);
      for (int o = 0; o < no; ++o)
        for (int i = 0; i < ni; ++i) {
          dp[m.layer_offset(l) + size_t(o) * ni + i] += d[o] * a[l][i];
          din[i] += d[o] * w[m.layer_offset(l) + size_t(o) * ni + i];
        }
      if (l > 0)
        for (int i = 0; i < ni; ++i) din[i] = a[l][i] > 0 ? bf16_round(din[i]) : 0.0;
      d = din;
    }
    for (int i = 0; i < n_in; ++i) dx[q * n_in + i] = d[i];
  }
}

double rel_l2(const std::vector<float>& a, const std::vector<double>& b) {
  double e = 0, r = 0;
  for (size_t i = 0; i < b.size(); ++i) {
    e += (a[i] - b[i]) * (a[i] - b[i]);
    r += b[i] * b[i];
  }
  return std::sqrt(e / std::max(r, 1e-300));
}

void check_bf16(nlohmann::json cfg, int64_t n) {
  cfg["precision"] = "bf16";
  SCOPED_TRACE(cfg.dump() + " n=" + std::to_string(n));
  Mlp m(cfg);
  ASSERT_EQ(m.precision(), Precision::kBf16);
  std::vector<float> pf(m.n_params());
  m.init_params(pf.data(), 5);
  std::vector<double> xd(size_t(n) * m.n_inputs());
  m.random_inputs(xd.data(), n, 11);
  std::vector<float> xf(xd.begin(), xd.end());
  std::mt19937 rng(3);
  std::normal_distribution<float> nd;
  std::vector<float> gf(size_t(n) * m.n_outputs());
  for (auto& v : gf) v = nd(rng);
  FastRun r = run_fast(m, xf, n, pf, gf);
  for (float v : r.y) ASSERT_TRUE(std::isfinite(v));
  std::vector<double> ye, dpe, dxe;
  bf16_emulated_reference(m, xf, n, pf, gf, ye, dpe, dxe);
  EXPECT_LT(max_rel_err(r.y, ye), 1e-3) << "forward vs emulated bf16";
  EXPECT_LT(max_rel_err(r.dp, dpe), 2e-3) << "d params vs emulated bf16";
  EXPECT_LT(max_rel_err(r.dx, dxe), 2e-3) << "d x vs emulated bf16";
  std::vector<double> pd(pf.begin(), pf.end()), gd(gf.begin(), gf.end()), yd(gf.size()), dpd, dxd;
  m.forward_reference(xd.data(), n, pd.data(), yd.data());
  backward_reference(m, xd, n, pd, gd, dpd, dxd);
  EXPECT_LT(rel_l2(r.y, yd), 1e-2) << "forward vs exact";
  EXPECT_LT(max_rel_err(r.y, yd), 2e-2) << "forward vs exact";
  if (n >= 64) {
    EXPECT_LT(rel_l2(r.dp, dpd), 0.15) << "d params vs exact";
    EXPECT_LT(rel_l2(r.dx, dxd), 0.15) << "d x vs exact";
  }
}

TEST(MlpBf16, WidthsDepthsAndBatchTailsMatchReferences) {
  PLENO_REQUIRE_BF16();
  for (int w : {16, 32, 64, 128, 256})
    for (int d : {0, 1, 2, 3}) {
      if (w == 256 && d > 2) continue;
      for (int64_t n : {1, 97, 250}) {
        const nlohmann::json cfg = {{"type", "mlp"},  {"n_input_dims", 19},    {"n_output_dims", 3},
                                    {"n_neurons", w}, {"n_hidden_layers", d}, {"output_activation", "sigmoid"}};
        check_bf16(cfg, n);
      }
    }
}

TEST(MlpBf16, RegisteredConfigsMatchReferences) {
  PLENO_REQUIRE_BF16();
  // Odd widths (33 -> 17, 5 -> 1, 27 inputs) exercise the zero pad column of the pair layouts.
  for (const auto& cfg : mlp_registered_configs())
    for (int64_t n : {37, 193}) check_bf16(cfg, n);
}

TEST(MlpBf16, LargeBatchOnTwoThreadsMatchesReferences) {
  PLENO_REQUIRE_BF16();
  ThreadPool::set_global_threads(2);
  check_bf16({{"type", "mlp"}, {"n_input_dims", 32}, {"n_output_dims", 16}, {"n_neurons", 64}, {"n_hidden_layers", 1},
              {"output_activation", "exp"}},
             5000);
  ThreadPool::set_global_threads(0);
}

// With inputs, weights and output gradients that bf16 holds exactly (multiples of 2^-6 below 2)
// a single linear layer has no rounding left but fp32 summation: the layouts must be exact.
TEST(MlpBf16, ExactOnBf16RepresentableLinearLayer) {
  PLENO_REQUIRE_BF16();
  for (int ni : {3, 16, 27, 33})
    for (int no : {1, 3, 16, 17, 64}) {
      SCOPED_TRACE("ni=" + std::to_string(ni) + " no=" + std::to_string(no));
      Mlp m(nlohmann::json{{"type", "mlp"}, {"n_input_dims", ni}, {"n_output_dims", no}, {"n_hidden_layers", 0},
                           {"precision", "bf16"}});
      const int64_t n = 101;
      std::mt19937 rng(ni * 100 + no);
      std::uniform_int_distribution<int> q(-64, 64);
      std::vector<float> p(m.n_params()), x(size_t(n) * ni), g(size_t(n) * no);
      for (auto& v : p) v = q(rng) / 64.0f;
      for (auto& v : x) v = q(rng) / 64.0f;
      for (auto& v : g) v = q(rng) / 64.0f;
      std::vector<double> pd(p.begin(), p.end()), xd(x.begin(), x.end()), gd(g.begin(), g.end()), yd(g.size()), dpd,
          dxd;
      m.forward_reference(xd.data(), n, pd.data(), yd.data());
      backward_reference(m, xd, n, pd, gd, dpd, dxd);
      FastRun r = run_fast(m, x, n, p, g);
      EXPECT_LT(max_rel_err(r.y, yd), 1e-6);
      EXPECT_LT(max_rel_err(r.dp, dpd), 1e-6);
      EXPECT_LT(max_rel_err(r.dx, dxd), 1e-6);
    }
}

TEST(MlpBf16, DiffersFromFp32ByRoundingOnlyAndIsDeterministic) {
  PLENO_REQUIRE_BF16();
  nlohmann::json cfg = {{"type", "mlp"}, {"n_input_dims", 32}, {"n_output_dims", 3}, {"n_neurons", 64},
                        {"n_hidden_layers", 2}, {"output_activation", "sigmoid"}};
  Mlp f32(cfg);
  cfg["precision"] = "bf16";
  Mlp b16(cfg);
  EXPECT_EQ(b16.config()["precision"], "bf16");
  EXPECT_EQ(Mlp(b16.config()).precision(), Precision::kBf16);
  const int64_t n = 4001;
  std::vector<float> p(f32.n_params()), x(size_t(n) * 32), g(size_t(n) * 3);
  f32.init_params(p.data(), 1);
  std::mt19937 rng(1);
  std::uniform_real_distribution<float> u(-1, 1);
  for (auto& v : x) v = u(rng);
  for (auto& v : g) v = u(rng);
  FastRun a = run_fast(f32, x, n, p, g), b = run_fast(b16, x, n, p, g);
  double dmax = 0;
  for (size_t i = 0; i < a.y.size(); ++i) dmax = std::max(dmax, double(std::abs(a.y[i] - b.y[i])));
  EXPECT_GT(dmax, 0.0);   // the bf16 products really ran
  EXPECT_LT(dmax, 1e-2);  // sigmoid outputs in (0, 1)
  for (int threads : {1, 2}) {
    ThreadPool::set_global_threads(threads);
    FastRun c = run_fast(b16, x, n, p, g), d = run_fast(b16, x, n, p, g);
    EXPECT_EQ(0, std::memcmp(c.dp.data(), d.dp.data(), sizeof(float) * c.dp.size())) << threads;
    EXPECT_EQ(0, std::memcmp(c.y.data(), d.y.data(), sizeof(float) * c.y.size())) << threads;
  }
  ThreadPool::set_global_threads(0);
}

// Mixed precision has to train as well as fp32, not just compute close values: fit a pattern
// of a few pixels' period (positional encoding, 2 x 64 MLP, Adam) both ways.
TEST(MlpBf16, TrainsAsWellAsFp32) {
  PLENO_REQUIRE_BF16();
  ImageF target(48, 40, 3);
  for (int y = 0; y < target.height; ++y)
    for (int x = 0; x < target.width; ++x)
      for (int c = 0; c < 3; ++c)
        target.at(x, y, c) = 0.5f + 0.4f * std::sin(0.9f * x * (c + 1) * 0.3f + 0.7f * y + 0.05f * x * y);
  double psnr[2], start = 0;
  for (int b = 0; b < 2; ++b) {
    ImageFitConfig c;
    c.hidden = 64;
    c.layers = 2;
    c.lr = 5e-3f;
    c.precision = b ? Precision::kBf16 : Precision::kFp32;
    ImageFitter f(target, c);
    ASSERT_EQ(f.mlp_precision(), c.precision);
    start = f.evaluate_psnr();
    for (int i = 0; i < 300; ++i) f.step();
    psnr[b] = f.evaluate_psnr();
  }
  EXPECT_GT(psnr[0], start + 8.0) << "fp32 " << psnr[0] << " from " << start;
  EXPECT_NEAR(psnr[1], psnr[0], 1.5) << "bf16 " << psnr[1] << " fp32 " << psnr[0];
}

TEST(MlpBf16, PrecisionConfigIsValidatedAndDefaultsToFp32) {
  EXPECT_EQ(Mlp(nlohmann::json{{"type", "mlp"}}).precision(), Precision::kFp32);
  EXPECT_EQ(Mlp(nlohmann::json{{"type", "mlp"}}).config()["precision"], "fp32");
  // bf16 resolves to bf16 exactly when the CPU can run it (else fp32, never an error).
  EXPECT_EQ(Mlp(nlohmann::json{{"type", "mlp"}, {"precision", "bf16"}}).precision(),
            bf16_available() ? Precision::kBf16 : Precision::kFp32);
  try {
    Mlp bad(nlohmann::json{{"type", "mlp"}, {"precision", "fp16"}});
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("precision"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace pleno
