// Encodings: closed-form values, layout, index selection, determinism and config errors. The
// finite-difference gradient check over the registered configs is in test_gradients.cpp.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <random>

#include "core/nn/encoding.h"
#include "core/util/error.h"
#include "core/util/thread_pool.h"

namespace pleno {
namespace {

constexpr double kPi = 3.14159265358979323846;

std::string error_of(const nlohmann::json& cfg) {
  try {
    make_module(cfg);
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

// ---------------------------------------------------------------- frequency

TEST(FrequencyEncoding, ValuesAndLayoutAtKnownInputs) {
  auto m = make_module({{"type", "frequency"}, {"n_dims_in", 2}, {"n_frequencies", 3}, {"include_input", true}});
  ASSERT_EQ(m->n_outputs(), 2 + 2 * 2 * 3);
  const float x[2] = {0.25f, -0.5f};
  std::vector<float> y(m->n_outputs());
  m->forward(x, 1, nullptr, y.data(), false);
  const double s = std::sqrt(0.5);
  // [x0, x1, (sin, cos) for x0 at k = 0, 1, 2, then for x1]
  const double want[] = {0.25, -0.5, s, s, 1, 0, 0, -1, -1, 0, 0, -1, 0, 1};
  for (int i = 0; i < m->n_outputs(); ++i) EXPECT_NEAR(y[i], want[i], 1e-6) << "output " << i;
}

TEST(FrequencyEncoding, WithoutInputHasOnlySinCos) {
  auto m = make_module({{"type", "frequency"}, {"n_dims_in", 1}, {"n_frequencies", 2}, {"include_input", false}});
  ASSERT_EQ(m->n_outputs(), 4);
  const float x = 1.0f / 6;
  float y[4];
  m->forward(&x, 1, nullptr, y, false);
  EXPECT_NEAR(y[0], 0.5, 1e-6);                 // sin(pi/6)
  EXPECT_NEAR(y[1], std::sqrt(3.0) / 2, 1e-6);  // cos(pi/6)
  EXPECT_NEAR(y[2], std::sqrt(3.0) / 2, 1e-6);  // sin(pi/3)
  EXPECT_NEAR(y[3], 0.5, 1e-6);                 // cos(pi/3)
}

TEST(FrequencyEncoding, HighOctavesStayAccurateInFp32) {
  // Phase reduction is exact, so sin(pi 2^k x) keeps fp32 accuracy where sinf(pi * 2^k * x) loses it.
  auto m = make_module({{"type", "frequency"}, {"n_dims_in", 1}, {"n_frequencies", 16}, {"include_input", false}});
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  double worst = 0;
  for (int t = 0; t < 2000; ++t) {
    const float x = u(rng);
    std::vector<float> y(m->n_outputs());
    std::vector<double> yd(m->n_outputs());
    const double xd = x;
    m->forward(&x, 1, nullptr, y.data(), false);
    m->forward_reference(&xd, 1, nullptr, yd.data());
    for (size_t i = 0; i < y.size(); ++i) worst = std::max(worst, std::abs(y[i] - yd[i]));
  }
  EXPECT_LT(worst, 1e-6);
}

TEST(FrequencyEncoding, SinCosPiMatchesDouble) {
  double worst = 0;
  for (int i = -200000; i <= 200000; ++i) {
    const float t = i * 0.000731f;
    float s, c;
    sincospi(t, s, c);
    worst = std::max({worst, std::abs(s - std::sin(kPi * double(t))), std::abs(c - std::cos(kPi * double(t)))});
  }
  EXPECT_LT(worst, 4e-7);
}

// ---------------------------------------------------------------- spherical harmonics

// Real SH from the general formula: sqrt(2) K_l^|m| P_l^|m|(cos theta) {cos, sin}(|m| phi),
// P with the Condon-Shortley phase, by the standard associated Legendre recurrences.
double legendre(int l, int m, double z) {
  double pmm = 1, s = std::sqrt(std::max(0.0, 1 - z * z));
  for (int i = 1; i <= m; ++i) pmm *= -(2 * i - 1) * s;
  if (l == m) return pmm;
  double pm1 = z * (2 * m + 1) * pmm;
  if (l == m + 1) return pm1;
  double pl = 0;
  for (int ll = m + 2; ll <= l; ++ll) {
    pl = ((2 * ll - 1) * z * pm1 - (ll + m - 1) * pmm) / (ll - m);
    pmm = pm1;
    pm1 = pl;
  }
  return pl;
}

double real_sh(int l, int m, double x, double y, double z) {
  const int am = std::abs(m);
  double fact = 1;
  for (int i = l - am + 1; i <= l + am; ++i) fact *= i;  // (l+|m|)! / (l-|m|)!
  const double k = std::sqrt((2 * l + 1) / (4 * kPi) / fact);
  const double phi = std::atan2(y, x);
  if (m == 0) return k * legendre(l, 0, z);
  return std::sqrt(2.0) * k * legendre(l, am, z) * (m > 0 ? std::cos(am * phi) : std::sin(am * phi));
}

TEST(SphericalHarmonics, MatchesGeneralFormula) {
  for (int deg = 1; deg <= 4; ++deg) {
    auto m = make_module({{"type", "spherical_harmonics"}, {"degree", deg}});
    ASSERT_EQ(m->n_outputs(), deg * deg);
    const int n = 50;
    std::vector<double> x(3 * n), yd(size_t(n) * deg * deg);
    m->random_inputs(x.data(), n, 11);
    std::vector<float> xf(x.begin(), x.end()), yf(yd.size());
    m->forward_reference(x.data(), n, nullptr, yd.data());
    m->forward(xf.data(), n, nullptr, yf.data(), false);
    for (int i = 0; i < n; ++i) {
      const double* d = &x[3 * i];
      EXPECT_NEAR(d[0] * d[0] + d[1] * d[1] + d[2] * d[2], 1.0, 1e-12) << "random_inputs gives unit vectors";
      for (int l = 0; l < deg; ++l)
        for (int mm = -l; mm <= l; ++mm) {
          const double want = real_sh(l, mm, d[0], d[1], d[2]);
          const size_t o = size_t(i) * deg * deg + l * l + l + mm;
          EXPECT_NEAR(yd[o], want, 1e-12) << "l " << l << " m " << mm;
          EXPECT_NEAR(yf[o], want, 1e-6) << "l " << l << " m " << mm;
        }
    }
  }
}

TEST(SphericalHarmonics, OrthonormalOnTheSphere) {
  // Product rule: midpoint in z = cos(theta) (dA = dz dphi) x uniform phi. The integrands are
  // polynomials of degree <= 6, so 64 phi nodes are exact and 4000 z nodes leave < 1e-6.
  auto m = make_module({{"type", "spherical_harmonics"}, {"degree", 4}});
  const int nz = 4000, nphi = 64, no = 16;
  std::vector<double> gram(no * no, 0.0), y(no);
  for (int a = 0; a < nz; ++a) {
    const double z = -1 + (a + 0.5) * 2.0 / nz, r = std::sqrt(1 - z * z);
    for (int b = 0; b < nphi; ++b) {
      const double phi = 2 * kPi * b / nphi;
      const double d[3] = {r * std::cos(phi), r * std::sin(phi), z};
      m->forward_reference(d, 1, nullptr, y.data());
      const double w = (2.0 / nz) * (2 * kPi / nphi);
      for (int i = 0; i < no; ++i)
        for (int j = 0; j < no; ++j) gram[i * no + j] += w * y[i] * y[j];
    }
  }
  for (int i = 0; i < no; ++i)
    for (int j = 0; j < no; ++j) EXPECT_NEAR(gram[i * no + j], i == j ? 1.0 : 0.0, 1e-5) << i << "," << j;
}

// ---------------------------------------------------------------- hash grid

const HashGridEncoding& as_grid(const std::unique_ptr<Module>& m) {
  auto* g = dynamic_cast<const HashGridEncoding*>(m.get());
  EXPECT_TRUE(g);
  return *g;
}

TEST(HashGrid, InstantNgpConfigLevels) {
  auto m = make_module(instant_ngp_hash_grid_config());
  const HashGridEncoding& g = as_grid(m);
  ASSERT_EQ(g.levels().size(), 16u);
  EXPECT_EQ(m->n_inputs(), 3);
  EXPECT_EQ(m->n_outputs(), 32);
  EXPECT_EQ(g.levels().front().resolution, 16);
  EXPECT_EQ(g.levels().back().resolution, 2048);
  EXPECT_NEAR(g.per_level_scale(), std::pow(128.0, 1.0 / 15), 1e-12);
  size_t offset = 0;
  int n_dense = 0;
  for (size_t l = 0; l < g.levels().size(); ++l) {
    const HashGridLevel& lv = g.levels()[l];
    const uint64_t dense = uint64_t(lv.resolution + 1) * (lv.resolution + 1) * (lv.resolution + 1);
    EXPECT_EQ(lv.hashed, dense > (1u << 19)) << "level " << l;
    EXPECT_EQ(lv.n_entries, lv.hashed ? (1u << 19) : (dense + 7) / 8 * 8) << "level " << l;
    EXPECT_EQ(lv.param_offset, offset);
    if (l > 0) {
      EXPECT_GT(lv.resolution, g.levels()[l - 1].resolution);
    }
    offset += lv.n_entries * 2;
    n_dense += !lv.hashed;
  }
  EXPECT_EQ(n_dense, 5);  // 16, 22, 31, 42, 58 cells are dense; 81 cells: 82^3 > 2^19 rows
  EXPECT_EQ(m->n_params(), offset);
  const auto groups = m->param_groups();
  ASSERT_EQ(groups.size(), 1u);
  EXPECT_TRUE(groups[0].sparse);
  EXPECT_FALSE(groups[0].weight_decay);
  EXPECT_EQ(groups[0].size, m->n_params());
}

TEST(HashGrid, InstantNgpConfigForwardMatchesReference) {
  auto m = make_module(instant_ngp_hash_grid_config());
  std::vector<float> p(m->n_params());
  m->init_params(p.data(), 5);
  for (float v : {p[0], p[p.size() / 2], p.back()}) EXPECT_LE(std::abs(v), 1e-4f);
  // Larger values than the init so errors are visible against the 1e-4 relative tolerance.
  std::mt19937 rng(1);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  for (float& v : p) v += u(rng);
  std::vector<double> pd(p.begin(), p.end());
  const int n = 19;
  std::vector<double> x(3 * n);
  m->random_inputs(x.data(), n, 2);
  std::vector<float> xf(x.begin(), x.end());
  for (size_t i = 0; i < x.size(); ++i) x[i] = xf[i];
  std::vector<float> y(size_t(n) * 32);
  std::vector<double> yd(y.size());
  m->forward(xf.data(), n, p.data(), y.data(), false);
  m->forward_reference(x.data(), n, pd.data(), yd.data());
  // fp32 position x * 2048 carries ~1e-4 cells of rounding at the finest level.
  for (size_t i = 0; i < y.size(); ++i) EXPECT_NEAR(y[i], yd[i], 1e-4 * (1 + std::abs(yd[i]))) << "output " << i;
}

TEST(HashGrid, VertexInputsReturnVertexFeatures) {
  for (int d : {2, 3}) {
    // One dense level (9^d rows fit into 2^10) and one hashed level (33^d do not).
    auto m = make_module({{"type", "hash_grid"},
                          {"n_dims_in", d},
                          {"n_levels", 2},
                          {"n_features_per_level", 2},
                          {"log2_hashmap_size", 10},
                          {"base_resolution", 8},
                          {"finest_resolution", 32}});
    const HashGridEncoding& g = as_grid(m);
    ASSERT_FALSE(g.levels()[0].hashed);
    ASSERT_TRUE(g.levels()[1].hashed);
    std::vector<float> p(m->n_params());
    for (size_t i = 0; i < p.size(); ++i) p[i] = float(i % 977) * 0.001f;
    std::mt19937 rng(d);
    for (int l = 0; l < 2; ++l) {
      const int N = g.levels()[l].resolution;
      std::uniform_int_distribution<int> pick(0, N);
      for (int t = 0; t < 20; ++t) {
        int c[3];
        float x[3];
        for (int j = 0; j < d; ++j) c[j] = pick(rng), x[j] = float(c[j]) / float(N);
        // Make x * N land exactly on the vertex in fp32.
        for (int j = 0; j < d; ++j)
          if (x[j] * float(N) != float(c[j])) x[j] = std::nextafter(x[j], 2.0f);
        float y[4];
        m->forward(x, 1, p.data(), y, false);
        const size_t row = g.levels()[l].param_offset + size_t(g.vertex_index(l, c)) * 2;
        EXPECT_EQ(y[2 * l], p[row]) << "d " << d << " level " << l;
        EXPECT_EQ(y[2 * l + 1], p[row + 1]) << "d " << d << " level " << l;
      }
    }
  }
}

TEST(HashGrid, DenseLevelIsExactTrilinearInterpolation) {
  auto m = make_module({{"type", "hash_grid"},
                        {"n_dims_in", 3},
                        {"n_levels", 1},
                        {"n_features_per_level", 1},
                        {"log2_hashmap_size", 12},
                        {"base_resolution", 5},
                        {"finest_resolution", 5}});
  const HashGridEncoding& g = as_grid(m);
  ASSERT_FALSE(g.levels()[0].hashed);
  std::vector<float> p(m->n_params());
  std::mt19937 rng(4);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  for (float& v : p) v = u(rng);
  for (int t = 0; t < 100; ++t) {
    float x[3];
    for (float& v : x) v = u(rng) * 0.5f + 0.5f;
    int c[3];
    double f[3];
    for (int j = 0; j < 3; ++j) {
      const double q = double(x[j]) * 5;
      c[j] = std::min(4, int(q));
      f[j] = q - c[j];
    }
    // Trilinear interpolation written out axis by axis.
    auto val = [&](int a, int b, int e) {
      const int v[3] = {c[0] + a, c[1] + b, c[2] + e};
      return double(p[v[0] + 6 * v[1] + 36 * v[2]]);  // dense row-major vertex index
    };
    auto lerp = [](double a, double b, double s) { return a + (b - a) * s; };
    const double want =
        lerp(lerp(lerp(val(0, 0, 0), val(1, 0, 0), f[0]), lerp(val(0, 1, 0), val(1, 1, 0), f[0]), f[1]),
             lerp(lerp(val(0, 0, 1), val(1, 0, 1), f[0]), lerp(val(0, 1, 1), val(1, 1, 1), f[0]), f[1]), f[2]);
    float y;
    m->forward(x, 1, p.data(), &y, false);
    EXPECT_NEAR(y, want, 2e-6);
  }
  // An affine function of the vertex coordinates is reproduced exactly (up to rounding).
  for (int k = 0; k < 6; ++k)
    for (int j = 0; j < 6; ++j)
      for (int i = 0; i < 6; ++i) p[i + 6 * j + 36 * k] = 0.5f * i - 0.25f * j + 0.125f * k + 1.0f;
  for (int t = 0; t < 100; ++t) {
    float x[3];
    for (float& v : x) v = u(rng) * 0.5f + 0.5f;
    float y;
    m->forward(x, 1, p.data(), &y, false);
    EXPECT_NEAR(y, 5 * (0.5 * x[0] - 0.25 * x[1] + 0.125 * x[2]) + 1.0, 2e-6);
  }
}

TEST(HashGrid, IndexSelectionDenseAndHashed) {
  auto m = make_module({{"type", "hash_grid"},
                        {"n_dims_in", 3},
                        {"n_levels", 3},
                        {"n_features_per_level", 2},
                        {"log2_hashmap_size", 12},
                        {"base_resolution", 7},
                        {"per_level_scale", 2.0}});
  const HashGridEncoding& g = as_grid(m);
  ASSERT_EQ(g.levels()[0].resolution, 7);   // 8^3 = 512 rows: dense
  ASSERT_EQ(g.levels()[1].resolution, 14);  // 15^3 = 3375 <= 4096: dense
  ASSERT_EQ(g.levels()[2].resolution, 28);  // 29^3 > 4096: hashed
  EXPECT_FALSE(g.levels()[0].hashed);
  EXPECT_FALSE(g.levels()[1].hashed);
  EXPECT_TRUE(g.levels()[2].hashed);
  EXPECT_EQ(g.levels()[0].n_entries, 512u);
  EXPECT_EQ(g.levels()[1].n_entries, 3376u);  // rounded up to 8 rows
  EXPECT_EQ(g.levels()[2].n_entries, 4096u);
  const int c[3] = {3, 5, 11};
  EXPECT_EQ(g.vertex_index(1, c), 3u + 5u * 15u + 11u * 225u);
  EXPECT_EQ(g.vertex_index(2, c), (3u ^ (5u * 2654435761u) ^ (11u * 805459861u)) & 4095u);
  auto m2 = make_module({{"type", "hash_grid"},
                         {"n_dims_in", 2},
                         {"n_levels", 2},
                         {"n_features_per_level", 1},
                         {"log2_hashmap_size", 6},
                         {"base_resolution", 7},
                         {"finest_resolution", 8}});
  const HashGridEncoding& g2 = as_grid(m2);
  EXPECT_FALSE(g2.levels()[0].hashed);  // 8^2 = 64 = 2^6 fits exactly
  EXPECT_TRUE(g2.levels()[1].hashed);   // 9^2 = 81 does not
  EXPECT_EQ(g2.vertex_index(0, c), 3u + 5u * 8u);
  EXPECT_EQ(g2.vertex_index(1, c), (3u ^ (5u * 2654435761u)) & 63u);
}

TEST(HashGrid, OutOfRangeInputsAreClamped) {
  auto m = make_module({{"type", "hash_grid"},
                        {"n_dims_in", 3},
                        {"n_levels", 3},
                        {"log2_hashmap_size", 10},
                        {"base_resolution", 4},
                        {"finest_resolution", 32}});
  std::vector<float> p(m->n_params());
  m->init_params(p.data(), 3);
  const float x[6] = {-0.5f, 2.0f, std::nanf(""), 0.0f, 1.0f, 0.0f};
  std::vector<float> y(2 * m->n_outputs()), dx(6, 7.0f), dy(y.size(), 1.0f), dp(p.size(), 0.0f);
  m->forward(x, 2, p.data(), y.data(), false);
  for (int i = 0; i < m->n_outputs(); ++i) EXPECT_EQ(y[i], y[m->n_outputs() + i]) << i;
  m->backward(nullptr, x, 2, p.data(), dy.data(), dp.data(), dx.data());
  for (int j = 0; j < 3; ++j) EXPECT_EQ(dx[j], 0.0f) << "clamped coordinate " << j;
  for (float v : dx) EXPECT_TRUE(std::isfinite(v));
}

TEST(HashGrid, InitIsUniformSmallAndSeeded) {
  auto m = make_module({{"type", "hash_grid"}, {"n_levels", 2}, {"log2_hashmap_size", 12}});
  std::vector<float> a(m->n_params()), b(m->n_params()), c(m->n_params());
  m->init_params(a.data(), 1);
  m->init_params(b.data(), 1);
  m->init_params(c.data(), 2);
  EXPECT_EQ(a, b);
  EXPECT_NE(a, c);
  double mean = 0, lo = 1, hi = -1;
  for (float v : a) mean += v, lo = std::min<double>(lo, v), hi = std::max<double>(hi, v);
  mean /= a.size();
  EXPECT_GE(lo, -1e-4);
  EXPECT_LE(hi, 1e-4);
  EXPECT_LT(lo, -0.99e-4);
  EXPECT_GT(hi, 0.99e-4);
  EXPECT_NEAR(mean, 0.0, 5e-6);
}

TEST(HashGrid, DeterministicAcrossRunsAndThreadCounts) {
  auto cfg = instant_ngp_hash_grid_config();
  cfg["log2_hashmap_size"] = 14;  // keeps the test small while 10 levels still hash
  auto m = make_module(cfg);
  std::vector<float> p(m->n_params());
  m->init_params(p.data(), 9);
  const int64_t n = 5000;
  std::vector<double> xd(3 * n);
  m->random_inputs(xd.data(), n, 4);
  std::vector<float> x(xd.begin(), xd.end()), dy(size_t(n) * 32);
  std::mt19937 rng(8);
  std::normal_distribution<float> g(0, 1);
  for (float& v : dy) v = g(rng);
  auto run = [&](int threads, std::vector<float>& y, std::vector<float>& dp, std::vector<float>& dx) {
    ThreadPool::set_global_threads(threads);
    y.assign(size_t(n) * 32, 0);
    dp.assign(p.size(), 0);
    dx.assign(x.size(), 0);
    auto ctx = m->forward(x.data(), n, p.data(), y.data(), true);
    m->backward(ctx.get(), x.data(), n, p.data(), dy.data(), dp.data(), dx.data());
  };
  std::vector<float> y0, dp0, dx0, y1, dp1, dx1;
  run(2, y0, dp0, dx0);
  for (int threads : {2, 1, 3}) {
    run(threads, y1, dp1, dx1);
    EXPECT_EQ(0, std::memcmp(y0.data(), y1.data(), y0.size() * 4)) << threads << " threads";
    EXPECT_EQ(0, std::memcmp(dp0.data(), dp1.data(), dp0.size() * 4)) << threads << " threads";
    EXPECT_EQ(0, std::memcmp(dx0.data(), dx1.data(), dx0.size() * 4)) << threads << " threads";
  }
  ThreadPool::set_global_threads(0);
  size_t touched = 0;
  for (float v : dp0) touched += v != 0.0f;
  EXPECT_GT(touched, 1000u);
}

TEST(HashGrid, RegisteredConfigsHaveDenseAndHashedLevels) {
  int grids = 0;
  for (const auto& cfg : encoding_registered_configs()) {
    if (cfg["type"] != "hash_grid") continue;
    ++grids;
    auto m = make_module(cfg);
    bool dense = false, hashed = false;
    for (const auto& lv : as_grid(m).levels()) (lv.hashed ? hashed : dense) = true;
    EXPECT_TRUE(dense && hashed) << cfg.dump();
  }
  EXPECT_GE(grids, 4);
}

// ---------------------------------------------------------------- configs

TEST(EncodingConfig, DefaultsAreFilledInAndRoundTrip) {
  for (const char* type : {"frequency", "hash_grid", "spherical_harmonics"}) {
    auto m = make_module({{"type", type}});
    const nlohmann::json c = m->config();
    EXPECT_EQ(make_module(c)->config(), c) << type;
  }
  EXPECT_EQ(make_module({{"type", "hash_grid"}})->config(), instant_ngp_hash_grid_config());
  auto sh = make_module({{"type", "spherical_harmonics"}})->config();
  EXPECT_EQ(sh["degree"], 4);
  auto pls = make_module({{"type", "hash_grid"}, {"per_level_scale", 1.5}})->config();
  EXPECT_EQ(pls["per_level_scale"], 1.5);
  EXPECT_FALSE(pls.contains("finest_resolution"));
  for (const auto& cfg : encoding_registered_configs()) EXPECT_EQ(make_module(cfg)->config(), cfg) << cfg.dump();
}

TEST(EncodingConfig, NotAnEncodingGivesNullptr) {
  EXPECT_EQ(make_encoding({{"type", "mlp"}}), nullptr);
  EXPECT_EQ(make_encoding(nlohmann::json::array()), nullptr);
}

TEST(EncodingConfig, BadValuesNameTheField) {
  auto hg = [](const char* key, nlohmann::json v) {
    nlohmann::json c = {{"type", "hash_grid"}};
    c[key] = v;
    return c;
  };
  EXPECT_EQ(error_of(hg("n_levels", 0)), "hash_grid: n_levels: expected 1..32, got 0");
  EXPECT_NE(error_of(hg("n_levels", 2.5)).find("hash_grid: n_levels: expected an integer"), std::string::npos);
  EXPECT_NE(error_of(hg("n_levels", "16")).find("hash_grid: n_levels:"), std::string::npos);
  EXPECT_EQ(error_of(hg("n_features_per_level", 3)), "hash_grid: n_features_per_level: expected 1, 2, 4 or 8, got 3");
  EXPECT_EQ(error_of(hg("n_dims_in", 4)), "hash_grid: n_dims_in: expected 2..3, got 4");
  EXPECT_NE(error_of(hg("log2_hashmap_size", 40)).find("hash_grid: log2_hashmap_size:"), std::string::npos);
  EXPECT_NE(error_of(hg("base_resolution", 0)).find("hash_grid: base_resolution:"), std::string::npos);
  EXPECT_NE(error_of(hg("finest_resolution", 8)).find("hash_grid: finest_resolution:"), std::string::npos);
  EXPECT_NE(error_of(hg("per_level_scale", 0.5)).find("hash_grid: per_level_scale:"), std::string::npos);
  EXPECT_NE(error_of(hg("per_level_scale", 16)).find("hash_grid: per_level_scale:"), std::string::npos);
  EXPECT_NE(error_of({{"type", "hash_grid"}, {"per_level_scale", 2}, {"finest_resolution", 512}})
                .find("hash_grid: per_level_scale: give either"),
            std::string::npos);
  EXPECT_NE(error_of(hg("levels", 16)).find("hash_grid: levels: unknown field"), std::string::npos);
  EXPECT_NE(error_of({{"type", "frequency"}, {"include_input", "yes"}}).find("frequency: include_input:"),
            std::string::npos);
  EXPECT_NE(error_of({{"type", "frequency"}, {"n_frequencies", -1}}).find("frequency: n_frequencies:"),
            std::string::npos);
  EXPECT_NE(error_of({{"type", "frequency"}, {"n_frequencies", 0}, {"include_input", false}})
                .find("frequency: n_frequencies:"),
            std::string::npos);
  EXPECT_EQ(error_of({{"type", "spherical_harmonics"}, {"degree", 5}}),
            "spherical_harmonics: degree: expected 1..4, got 5");
  EXPECT_NE(error_of({{"type", "spherical_harmonics"}, {"n_dims_in", 2}}).find("spherical_harmonics: n_dims_in:"),
            std::string::npos);
}

}  // namespace
}  // namespace pleno
