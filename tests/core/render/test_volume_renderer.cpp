// The stiff and extreme suite of the volume renderer (issue 4, cases 1-17), in fp32 production
// code, plus finite-difference checks of the compositing backward against a double-precision
// reference. Every case also checks that no output or gradient is NaN or inf (except the
// documented depth sentinel kNoDepth).
#include <gtest/gtest.h>

#include <bit>

#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include "core/study/analytic_fields.h"
#include "core/image/metrics.h"
#include "core/camera/rays.h"
#include "core/render/sampler.h"
#include "core/render/volume_renderer.h"

namespace pleno {
namespace {

constexpr float kInf = std::numeric_limits<float>::infinity();

// One or more rays of explicit samples.
struct Batch {
  std::vector<int64_t> offsets{0};
  std::vector<float> t0, t1, sigma, rgb;
  // Appends a sample to the ray being built; call end_ray() after its last sample.
  void add(float a, float b, float s, float r = 0.5f, float g = 0.5f, float bl = 0.5f) {
    t0.push_back(a);
    t1.push_back(b);
    sigma.push_back(s);
    rgb.insert(rgb.end(), {r, g, bl});
  }
  void end_ray() { offsets.push_back(int64_t(t0.size())); }
  PackedSamples view() const {
    return PackedSamples{int64_t(offsets.size()) - 1, offsets.data(), t0.data(), t1.data()};
  }
  int64_t n_rays() const { return int64_t(offsets.size()) - 1; }
};

struct Grads {
  std::vector<float> d_sigma, d_rgb;
};

Grads backward(const Batch& b, const CompositeOptions& opt, const std::vector<float>& g_rgb,
               const std::vector<float>* g_o = nullptr, const std::vector<float>* g_d = nullptr) {
  Grads g;
  g.d_sigma.assign(b.t0.size(), -7.0f);  // poison: every entry must be written
  g.d_rgb.assign(b.rgb.size(), -7.0f);
  composite_backward(b.view(), b.sigma.data(), b.rgb.data(), opt, g_rgb.data(), g_o ? g_o->data() : nullptr,
                     g_d ? g_d->data() : nullptr, g.d_sigma.data(), g.d_rgb.data());
  return g;
}

void expect_all_finite(const std::vector<float>& v, const char* what) {
  for (size_t i = 0; i < v.size(); ++i) ASSERT_TRUE(std::isfinite(v[i])) << what << "[" << i << "] = " << v[i];
}

void expect_outputs_finite(const CompositeResult& r) {
  expect_all_finite(r.rgb, "rgb");
  expect_all_finite(r.opacity, "opacity");
  expect_all_finite(r.weights, "weights");
  for (float d : r.depth) ASSERT_TRUE(std::isfinite(d) || d == kNoDepth) << d;
}

// Full check of a batch: forward finite, backward finite with all three loss terms active.
void expect_gradients_finite(const Batch& b, const CompositeOptions& opt) {
  std::vector<float> g(size_t(b.n_rays()) * 3, 0.7f), go(size_t(b.n_rays()), -0.3f), gd(size_t(b.n_rays()), 0.2f);
  Grads gr = backward(b, opt, g, &go, &gd);
  expect_all_finite(gr.d_sigma, "d_sigma");
  expect_all_finite(gr.d_rgb, "d_rgb");
}

// ---- double-precision reference: the textbook product form, independent of the production code ----
struct RefOut {
  double rgb[3] = {0, 0, 0};
  double opacity = 0, depth = 0;
};

RefOut reference(const std::vector<double>& t0, const std::vector<double>& t1, const std::vector<double>& sigma,
                 const std::vector<double>& rgb, const double bg[3], double t_stop) {
  RefOut o;
  double T = 1;
  for (size_t i = 0; i < t0.size(); ++i) {
    if (T < t_stop) break;
    const double delta = t1[i] - t0[i];
    const double alpha = 1.0 - std::exp(-sigma[i] * delta);
    const double w = T * alpha;
    for (int c = 0; c < 3; ++c) o.rgb[c] += w * rgb[3 * i + c];
    o.depth += w * 0.5 * (t0[i] + t1[i]);
    T *= 1.0 - alpha;
  }
  o.opacity = 1.0 - T;
  for (int c = 0; c < 3; ++c) o.rgb[c] += T * bg[c];
  return o;
}

// Central differences of L = g . C + g_o O + g_d D of the double reference at the fp32 inputs,
// compared to the fp32 backward, for a single ray.
void check_fd(const Batch& b, const CompositeOptions& opt, double tol) {
  ASSERT_EQ(b.n_rays(), 1);
  const size_t n = b.t0.size();
  std::vector<double> t0(b.t0.begin(), b.t0.end()), t1(b.t1.begin(), b.t1.end()), s(b.sigma.begin(), b.sigma.end()),
      c(b.rgb.begin(), b.rgb.end());
  const double bg[3] = {opt.background[0], opt.background[1], opt.background[2]};
  const double g[3] = {0.8, -0.5, 0.3}, go = 0.45, gd = -0.25;
  auto loss = [&]() {
    RefOut r = reference(t0, t1, s, c, bg, opt.t_stop);
    return g[0] * r.rgb[0] + g[1] * r.rgb[1] + g[2] * r.rgb[2] + go * r.opacity + gd * r.depth;
  };
  std::vector<float> gf = {float(g[0]), float(g[1]), float(g[2])}, gof = {float(go)}, gdf = {float(gd)};
  Grads gr = backward(b, opt, gf, &gof, &gdf);
  expect_all_finite(gr.d_sigma, "d_sigma");
  expect_all_finite(gr.d_rgb, "d_rgb");
  for (size_t i = 0; i < n; ++i) {
    const double h = 1e-6 * std::max(1.0, std::abs(s[i]));
    const double keep = s[i];
    s[i] = keep + h;
    const double lp = loss();
    s[i] = keep - h;
    const double lm = loss();
    s[i] = keep;
    const double fd = (lp - lm) / (2 * h);
    EXPECT_NEAR(gr.d_sigma[i], fd, tol * (1 + std::abs(fd))) << "d_sigma[" << i << "]";
    for (int ch = 0; ch < 3; ++ch) {
      const double kc = c[3 * i + ch];
      c[3 * i + ch] = kc + 1e-6;
      const double cp = loss();
      c[3 * i + ch] = kc - 1e-6;
      const double cm = loss();
      c[3 * i + ch] = kc;
      const double fdc = (cp - cm) / 2e-6;
      EXPECT_NEAR(gr.d_rgb[3 * i + ch], fdc, tol * (1 + std::abs(fdc))) << "d_rgb[" << i << "][" << ch << "]";
    }
  }
}

Batch random_ray(uint64_t seed, int n, double sigma_scale) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<float> u(0, 1);
  Batch b;
  float t = 0.5f;
  for (int i = 0; i < n; ++i) {
    const float dt = 0.02f + 0.1f * u(rng);
    const float gap = u(rng) < 0.2f ? 0.05f : 0.0f;  // gaps: skipped empty space
    b.add(t + gap, t + gap + dt, float(sigma_scale * u(rng)), u(rng), u(rng), u(rng));
    t += gap + dt;
  }
  b.end_ray();
  return b;
}

CompositeOptions opts(float t_stop = kDefaultTransmittanceStop, Eigen::Vector3f bg = {0.2f, 0.6f, 0.9f}) {
  CompositeOptions o;
  o.t_stop = t_stop;
  o.background = bg;
  return o;
}

// ---- forward agrees with the reference on ordinary rays ----
TEST(VolumeRenderer, ForwardMatchesDoubleReference) {
  for (uint64_t seed = 1; seed <= 20; ++seed) {
    Batch b = random_ray(seed, 40, seed % 2 ? 3.0 : 20.0);
    CompositeOptions o = opts(0.0f);
    CompositeResult r = composite(b.view(), b.sigma.data(), b.rgb.data(), o, true);
    expect_outputs_finite(r);
    std::vector<double> t0(b.t0.begin(), b.t0.end()), t1(b.t1.begin(), b.t1.end()), s(b.sigma.begin(), b.sigma.end()),
        c(b.rgb.begin(), b.rgb.end());
    const double bg[3] = {0.2, 0.6, 0.9};
    RefOut ref = reference(t0, t1, s, c, bg, 0.0);
    for (int ch = 0; ch < 3; ++ch) EXPECT_NEAR(r.rgb[ch], ref.rgb[ch], 2e-6);
    EXPECT_NEAR(r.opacity[0], ref.opacity, 2e-6);
    EXPECT_NEAR(r.depth[0], ref.depth, 2e-5);
  }
}

// Compositing a ray in pieces of any sizes gives composite_forward's result bit for bit, and
// says when the ray has stopped (so a renderer stops marching it).
TEST(VolumeRenderer, CompositingInPiecesEqualsOnePass) {
  std::mt19937_64 rng(5);
  for (uint64_t seed = 1; seed <= 40; ++seed) {
    SCOPED_TRACE(seed);
    Batch b = random_ray(seed, 60, seed % 2 ? 2.0 : 40.0);
    const CompositeOptions o = opts(seed % 4 == 0 ? 0.0f : 1e-3f);
    CompositeResult whole = composite(b.view(), b.sigma.data(), b.rgb.data(), o);
    RayCompositeState st;
    int64_t at = 0, composited = 0;
    while (at < int64_t(b.t0.size())) {
      const int64_t end = std::min<int64_t>(int64_t(b.t0.size()), at + 1 + int64_t(rng() % 9));
      const bool stopped_before = st.stopped;
      const int64_t n = composite_continue(st, at, end, b.t0.data(), b.t1.data(), b.sigma.data(), b.rgb.data(), o.t_stop);
      if (stopped_before) {
        EXPECT_EQ(n, 0);
      }
      composited += n;
      at = end;
    }
    float rgb[3], opacity, depth;
    composite_finish(st, o.background.data(), rgb, &opacity, &depth);
    for (int c = 0; c < 3; ++c) EXPECT_EQ(rgb[c], whole.rgb[c]);
    EXPECT_EQ(opacity, whole.opacity[0]);
    EXPECT_EQ(depth, whole.depth[0]);
    EXPECT_EQ(composited, whole.n_composited[0]);
    // Stopped exactly when the transmittance left is under the threshold.
    const double T = std::exp(-st.S);
    EXPECT_EQ(st.stopped, T < o.t_stop || T == 0.0);
  }
}

// ---- FD gradient checks ----
TEST(VolumeRenderer, BackwardMatchesFiniteDifferencesOfDoubleReference) {
  for (uint64_t seed = 1; seed <= 12; ++seed) {
    SCOPED_TRACE(seed);
    Batch b = random_ray(seed, 24, seed % 3 == 0 ? 30.0 : 3.0);
    check_fd(b, opts(0.0f), 2e-5);
  }
}

TEST(VolumeRenderer, BackwardMatchesFiniteDifferencesWithEarlyTermination) {
  // Densities chosen so T crosses 1e-4 well inside a segment: the FD step cannot move the stop.
  Batch b;
  for (int i = 0; i < 20; ++i) b.add(0.1f * i, 0.1f * (i + 1), i == 6 ? 40.0f : 2.0f, 0.1f * i, 0.3f, 1.0f - 0.04f * i);
  b.end_ray();
  check_fd(b, opts(1e-4f), 2e-5);
}

TEST(VolumeRenderer, MultiRayBackwardEqualsPerRayAndIsDeterministic) {
  Batch all;
  std::vector<Batch> singles;
  for (uint64_t s = 0; s < 300; ++s) {
    Batch b = random_ray(100 + s, int(s % 17), 5.0);  // includes rays with 0 samples
    singles.push_back(b);
    for (size_t i = 0; i < b.t0.size(); ++i)
      all.add(b.t0[i], b.t1[i], b.sigma[i], b.rgb[3 * i], b.rgb[3 * i + 1], b.rgb[3 * i + 2]);
    all.end_ray();
  }
  ASSERT_EQ(all.n_rays(), 300);
  CompositeOptions o = opts();
  CompositeResult r1 = composite(all.view(), all.sigma.data(), all.rgb.data(), o, true);
  CompositeResult r2 = composite(all.view(), all.sigma.data(), all.rgb.data(), o, true);
  EXPECT_EQ(r1.rgb, r2.rgb);
  EXPECT_EQ(r1.weights, r2.weights);
  for (size_t k = 0; k < singles.size(); ++k) {
    CompositeResult rs = composite(singles[k].view(), singles[k].sigma.data(), singles[k].rgb.data(), o);
    for (int c = 0; c < 3; ++c) EXPECT_EQ(rs.rgb[c], r1.rgb[3 * k + c]);
  }
  std::vector<float> g(900, 0.5f);
  Grads a = backward(all, o, g), b = backward(all, o, g);
  EXPECT_EQ(a.d_sigma, b.d_sigma);
  expect_all_finite(a.d_sigma, "d_sigma");
}

// The forward's tape spares the backward its recomputation and changes no float: rays with
// early termination, zero-sample rays, and the stiff cases (huge, infinite, NaN and negative
// densities, zero-length and unbounded segments), with all three loss terms and per-ray
// backgrounds.
TEST(VolumeRenderer, BackwardFromTheForwardsTapeEqualsRecomputingIt) {
  Batch all;
  for (uint64_t s = 0; s < 200; ++s) {
    const Batch b = random_ray(500 + s, int(s % 23), s % 3 == 0 ? 60.0 : 4.0);
    for (size_t i = 0; i < b.t0.size(); ++i)
      all.add(b.t0[i], b.t1[i], b.sigma[i], b.rgb[3 * i], b.rgb[3 * i + 1], b.rgb[3 * i + 2]);
    all.end_ray();
  }
  const float nan = std::numeric_limits<float>::quiet_NaN();
  for (const float odd : {1e30f, kInf, nan, -3.0f, 0.0f}) {
    all.add(0.5f, 0.6f, 2.0f);
    all.add(0.6f, 0.6f, odd);  // zero length
    all.add(0.6f, 0.7f, odd);
    all.add(0.7f, kInf, 1.0f);  // unbounded
    all.end_ray();
  }
  const int64_t nr = all.n_rays();
  std::vector<float> bg(static_cast<size_t>(nr) * 3), g(static_cast<size_t>(nr) * 3), go(static_cast<size_t>(nr)),
      gd(static_cast<size_t>(nr));
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(-1, 1);
  for (float& v : bg) v = 0.5f + 0.5f * u(rng);
  for (auto* v : {&g, &go, &gd})
    for (float& x : *v) x = u(rng);
  for (const float t_stop : {kDefaultTransmittanceStop, 0.0f, 0.3f}) {
    CompositeOptions o = opts(t_stop);
    o.background_per_ray = bg.data();
    std::vector<float> rgb(size_t(nr) * 3);
    CompositeTape tape;
    CompositeOutputs out;
    out.rgb = rgb.data();
    out.tape = &tape;
    composite_forward(all.view(), all.sigma.data(), all.rgb.data(), o, out);
    Grads a = backward(all, o, g, &go, &gd), b;
    b.d_sigma.assign(all.t0.size(), -7.0f);
    b.d_rgb.assign(all.rgb.size(), -7.0f);
    composite_backward(all.view(), all.sigma.data(), all.rgb.data(), o, g.data(), go.data(), gd.data(),
                       b.d_sigma.data(), b.d_rgb.data(), &tape);
    for (size_t i = 0; i < a.d_sigma.size(); ++i)
      ASSERT_EQ(std::bit_cast<uint32_t>(a.d_sigma[i]), std::bit_cast<uint32_t>(b.d_sigma[i]))
          << "d_sigma[" << i << "] t_stop " << t_stop;
    for (size_t i = 0; i < a.d_rgb.size(); ++i)
      ASSERT_EQ(std::bit_cast<uint32_t>(a.d_rgb[i]), std::bit_cast<uint32_t>(b.d_rgb[i]))
          << "d_rgb[" << i << "] t_stop " << t_stop;
  }
}

// Case 1: sigma = 1e30 at the first sample.
TEST(StiffSuite, Case01HugeDensityAtFirstSample) {
  Batch b;
  b.add(1.0f, 1.1f, 1e30f, 0.9f, 0.1f, 0.4f);
  for (int i = 1; i < 8; ++i) b.add(1.0f + 0.1f * i, 1.1f + 0.1f * i, 3.0f, 0.2f, 0.2f, 0.2f);
  b.end_ray();
  CompositeOptions o = opts(0.0f);
  CompositeResult r = composite(b.view(), b.sigma.data(), b.rgb.data(), o, true);
  expect_outputs_finite(r);
  EXPECT_EQ(r.weights[0], 1.0f);
  for (int i = 1; i < 8; ++i) EXPECT_EQ(r.weights[i], 0.0f);
  EXPECT_EQ(r.rgb[0], 0.9f);
  EXPECT_EQ(r.rgb[1], 0.1f);
  EXPECT_EQ(r.rgb[2], 0.4f);
  EXPECT_EQ(r.opacity[0], 1.0f);  // background weight 1 - opacity = 0
  EXPECT_FLOAT_EQ(r.depth[0], 1.05f);
  expect_gradients_finite(b, o);
  expect_gradients_finite(b, opts());
}

// Case 2: sigma = 1e38 with delta = 10: tau overflows fp32; alpha is exactly 1.
TEST(StiffSuite, Case02TauOverflowGivesAlphaExactlyOne) {
  Batch b;
  b.add(0.0f, 10.0f, 1e38f, 0.3f, 0.6f, 0.9f);
  b.add(10.0f, 20.0f, 1.0f);
  b.end_ray();
  EXPECT_TRUE(std::isinf(1e38f * 10.0f));  // the fp32 product overflows
  CompositeResult r = composite(b.view(), b.sigma.data(), b.rgb.data(), opts(0.0f), true);
  expect_outputs_finite(r);
  EXPECT_EQ(r.weights[0], 1.0f);
  EXPECT_EQ(r.weights[1], 0.0f);
  EXPECT_EQ(r.opacity[0], 1.0f);
  EXPECT_EQ(r.rgb[0], 0.3f);
  expect_gradients_finite(b, opts(0.0f));
}

// Case 3: sigma = inf with delta = 0: tau = 0.
TEST(StiffSuite, Case03InfiniteDensityOnZeroLengthSegment) {
  Batch b;
  b.add(0.5f, 0.5f, kInf, 1.0f, 0.0f, 0.0f);
  b.add(0.5f, 1.5f, 1.0f, 0.0f, 1.0f, 0.0f);
  b.end_ray();
  CompositeResult r = composite(b.view(), b.sigma.data(), b.rgb.data(), opts(0.0f, {0, 0, 0}), true);
  expect_outputs_finite(r);
  EXPECT_EQ(r.weights[0], 0.0f);
  EXPECT_NEAR(r.weights[1], 1.0 - std::exp(-1.0), 1e-7);
  EXPECT_EQ(r.rgb[0], 0.0f);
  EXPECT_NEAR(r.rgb[1], 1.0 - std::exp(-1.0), 1e-7);
  expect_gradients_finite(b, opts(0.0f));
  Grads g = backward(b, opts(0.0f), {1, 1, 1});
  EXPECT_EQ(g.d_sigma[0], 0.0f);  // clamped input: no gradient
}

// Case 4: all-zero density: colour equals the background bit for bit; depth is kNoDepth.
TEST(StiffSuite, Case04ZeroDensityIsBackgroundBitForBit) {
  Batch b;
  for (int i = 0; i < 16; ++i) b.add(0.1f * i, 0.1f * (i + 1), 0.0f, 0.9f, 0.9f, 0.9f);
  b.add(1.6f, kInf, 0.0f);  // even an unbounded last segment
  b.end_ray();
  b.end_ray();  // and a ray with no samples at all
  const Eigen::Vector3f bg(0.123456789f, 0.7f, 1.0f / 3.0f);
  CompositeResult r = composite(b.view(), b.sigma.data(), b.rgb.data(), opts(kDefaultTransmittanceStop, bg), true);
  for (int ray = 0; ray < 2; ++ray) {
    for (int c = 0; c < 3; ++c) EXPECT_EQ(r.rgb[3 * ray + c], bg[c]);
    EXPECT_EQ(r.opacity[ray], 0.0f);
    EXPECT_EQ(r.depth[ray], kNoDepth);
  }
  for (float w : r.weights) EXPECT_EQ(w, 0.0f);
  expect_gradients_finite(b, opts(kDefaultTransmittanceStop, bg));
}

// Case 5: infinite last segment: weight 0 when sigma = 0, alpha = 1 when sigma > 0.
TEST(StiffSuite, Case05InfiniteLastSegment) {
  for (float s : {0.0f, 1e-6f, 2.0f, kInf}) {
    SCOPED_TRACE(s);
    Batch b;
    b.add(0.0f, 1.0f, 0.5f, 0.2f, 0.2f, 0.2f);
    b.add(1.0f, kInf, s, 0.8f, 0.1f, 0.5f);
    b.end_ray();
    CompositeResult r = composite(b.view(), b.sigma.data(), b.rgb.data(), opts(0.0f), true);
    expect_outputs_finite(r);
    const double T1 = std::exp(-0.5);
    if (s == 0.0f) {
      EXPECT_EQ(r.weights[1], 0.0f);
      EXPECT_NEAR(r.opacity[0], 1 - T1, 1e-7);
    } else {
      EXPECT_NEAR(r.weights[1], T1, 1e-7);  // alpha = 1: all remaining light stops here
      EXPECT_EQ(r.opacity[0], 1.0f);
      EXPECT_NEAR(r.depth[0], (1 - T1) * 0.5 + T1 * 1.0, 1e-6);  // an unbounded segment sits at its start
    }
    expect_gradients_finite(b, opts(0.0f));
  }
}

// Case 6: duplicate t (delta = 0) gives alpha 0, whatever the density.
TEST(StiffSuite, Case06DuplicateTHasAlphaZero) {
  Batch b;
  b.add(0.0f, 0.5f, 1.0f);
  b.add(0.5f, 0.5f, 5.0f, 1, 0, 0);
  b.add(0.5f, 0.5f, 1e30f, 1, 0, 0);
  b.add(0.5f, 1.0f, 1.0f);
  b.end_ray();
  CompositeResult r = composite(b.view(), b.sigma.data(), b.rgb.data(), opts(0.0f), true);
  expect_outputs_finite(r);
  EXPECT_EQ(r.weights[1], 0.0f);
  EXPECT_EQ(r.weights[2], 0.0f);
  EXPECT_NEAR(r.opacity[0], 1 - std::exp(-1.0), 1e-7);
  expect_gradients_finite(b, opts(0.0f));
}

// Case 7: tau = 1e-9: alpha = 1e-9 within 1e-6 relative (1 - exp(-tau) gives 0 in fp32).
TEST(StiffSuite, Case07TinyTauKeepsItsAlpha) {
  volatile float tau = 1e-9f;
  EXPECT_EQ(1.0f - std::exp(-tau), 0.0f);  // the naive formula loses it entirely
  Batch b;
  b.add(2.0f, 3.0f, 1e-9f);
  b.end_ray();
  CompositeResult r = composite(b.view(), b.sigma.data(), b.rgb.data(), opts(0.0f), true);
  EXPECT_NEAR(r.weights[0], 1e-9, 1e-15);
  EXPECT_NEAR(r.opacity[0], 1e-9, 1e-15);
  EXPECT_NEAR(r.depth[0], 2.5e-9, 2.5e-15);
  expect_gradients_finite(b, opts(0.0f));
}

// Case 8: N segments of tau = 1 / N: opacity 1 - 1/e = 0.6321206 within 1e-5.
TEST(StiffSuite, Case08ManyTinySegmentsDoNotDrift) {
  for (int64_t n : {int64_t(100000), int64_t(1000000), int64_t(10000000)}) {
    SCOPED_TRACE(n);
    // Unit-length segments t = i (exact in fp32 below 2^24) with sigma = 1 / N.
    Batch b;
    b.t0.resize(size_t(n));
    b.t1.resize(size_t(n));
    b.sigma.assign(size_t(n), 1.0f / float(n));
    b.rgb.assign(size_t(n) * 3, 1.0f);
    for (int64_t i = 0; i < n; ++i) {
      b.t0[size_t(i)] = float(i);
      b.t1[size_t(i)] = float(i + 1);
    }
    b.end_ray();
    CompositeResult r = composite(b.view(), b.sigma.data(), b.rgb.data(), opts(0.0f, {0, 0, 0}));
    const double expected = 1.0 - std::exp(-double(n) * double(1.0f / float(n)));  // tau in fp32 is 1/N rounded
    EXPECT_NEAR(r.opacity[0], 0.6321206f, 1e-5f);
    EXPECT_NEAR(r.opacity[0], expected, 1e-7);
    EXPECT_NEAR(r.rgb[0], 0.6321206f, 1e-5f);
    if (n <= 100000) {
      // Segments of length 1 / N on [0, 1] (deltas from rounded fp32 t) with sigma = 1.
      for (int64_t i = 0; i < n; ++i) {
        b.t0[size_t(i)] = float(double(i) / double(n));
        b.t1[size_t(i)] = float(double(i + 1) / double(n));
      }
      std::fill(b.sigma.begin(), b.sigma.end(), 1.0f);
      CompositeResult r2 = composite(b.view(), b.sigma.data(), b.rgb.data(), opts(0.0f, {0, 0, 0}));
      EXPECT_NEAR(r2.opacity[0], 0.6321206f, 1e-5f);
    }
  }
}

// Case 9: the optical depth passes 104: transmittance underflows to 0 and later weights are 0.
TEST(StiffSuite, Case09TransmittanceUnderflow) {
  EXPECT_EQ(std::exp(-104.0f), 0.0f);  // fp32 exp underflows past ~103.97
  Batch b;
  for (int i = 0; i < 10; ++i) b.add(float(i), float(i + 1), 30.0f, 0.1f * i, 0.5f, 0.5f);
  b.end_ray();
  for (float ts : {0.0f, kDefaultTransmittanceStop}) {
    CompositeResult r = composite(b.view(), b.sigma.data(), b.rgb.data(), opts(ts), true);
    expect_outputs_finite(r);
    EXPECT_EQ(r.opacity[0], 1.0f);
    for (int i = 4; i < 10; ++i) EXPECT_EQ(r.weights[i], 0.0f) << i;  // sum tau before sample 4 is 120 > 104
    Grads g = backward(b, opts(ts), {1, -1, 1});
    for (int i = 4; i < 10; ++i) EXPECT_EQ(g.d_sigma[i], 0.0f);
    expect_gradients_finite(b, opts(ts));
  }
}

// Case 10: early termination against the full march: colour difference <= 1e-4 (= t_stop).
TEST(StiffSuite, Case10EarlyTerminationErrorIsBounded) {
  int terminated = 0;
  for (uint64_t seed = 0; seed < 200; ++seed) {
    Batch b = random_ray(seed + 1000, 200, 1.0 + double(seed % 10));
    CompositeResult full = composite(b.view(), b.sigma.data(), b.rgb.data(), opts(0.0f));
    CompositeResult et = composite(b.view(), b.sigma.data(), b.rgb.data(), opts(1e-4f));
    if (et.n_composited[0] < full.n_composited[0]) ++terminated;
    // The bound is exact in the double accumulators; the fp32 outputs add one rounding each.
    const float tol = 1e-4f + 2 * std::numeric_limits<float>::epsilon();
    for (int c = 0; c < 3; ++c) EXPECT_LE(std::abs(full.rgb[c] - et.rgb[c]), tol);
    EXPECT_LE(std::abs(full.opacity[0] - et.opacity[0]), tol);
  }
  EXPECT_GT(terminated, 100);  // the bound was exercised, not vacuous
  // A looser threshold gives a proportionally looser (still respected) bound.
  Batch b = random_ray(5, 200, 4.0);
  CompositeResult full = composite(b.view(), b.sigma.data(), b.rgb.data(), opts(0.0f));
  CompositeResult et = composite(b.view(), b.sigma.data(), b.rgb.data(), opts(1e-2f));
  EXPECT_LT(et.n_composited[0], full.n_composited[0]);
  for (int c = 0; c < 3; ++c) EXPECT_LE(std::abs(full.rgb[c] - et.rgb[c]), 1e-2f);
}

// Case 11: an opaque sample mid-ray; gradients of the earlier samples match the double reference.
TEST(StiffSuite, Case11OpaqueSampleMidRay) {
  Batch b;
  for (int i = 0; i < 12; ++i)
    b.add(0.1f * i, 0.1f * (i + 1), i == 5 ? 300.0f : 0.7f, 0.05f * i, 1.0f - 0.05f * i, 0.5f);
  b.end_ray();
  check_fd(b, opts(1e-4f), 2e-5);
  check_fd(b, opts(0.0f), 2e-5);
  Grads g = backward(b, opts(1e-4f), {1, 1, 1});
  for (int i = 6; i < 12; ++i) {
    EXPECT_EQ(g.d_sigma[i], 0.0f);
    EXPECT_EQ(g.d_rgb[3 * i], 0.0f);
  }
}

// Cases 12-14 go through the real pipeline: rays -> AABB -> stratified sampler -> composite.
struct Pipeline {
  SampleBuffer samples;
  CompositeResult result;
  std::vector<float> sigma, rgb;
};

Pipeline render_constant(const RayBatch& rays, const Eigen::AlignedBox3f& box, float sigma, float near, int n,
                         const CompositeOptions& o) {
  Pipeline p;
  std::vector<RayInterval> iv = intersect_aabb(rays, box, near);
  p.samples = sample_stratified(iv, StratifiedOptions{n, false, 0});
  p.sigma.assign(size_t(p.samples.n_samples()), sigma);
  p.rgb.assign(size_t(p.samples.n_samples()) * 3, 0.25f);
  p.result = composite(p.samples.view(), p.sigma.data(), p.rgb.data(), o, true);
  return p;
}

// Case 12: in a face plane, grazing an edge, a -1e-6 component: miss or zero-length, background, no NaN.
TEST(StiffSuite, Case12DegenerateRaysGiveBackground) {
  const Eigen::AlignedBox3f box(Eigen::Vector3f(-1, -1, -1), Eigen::Vector3f(1, 1, 1));
  RayBatch rays;
  rays.resize(6);
  rays.set(0, Ray{{-3, -1, 0}, {1, 0, 0}});                                   // in the face plane y = -1
  rays.set(1, Ray{{-3, 1, 0}, {1, -0.0f, 0}});                                // in y = 1, signed zero
  rays.set(2, Ray{{-2, 0, 0}, Eigen::Vector3f(1, -1, 0).normalized()});       // grazes the edge x = y = -1
  rays.set(3, Ray{{-2, 0, 2}, Eigen::Vector3f(1, -1, -1).normalized()});      // touches a corner only
  rays.set(4, Ray{{-3, -1, 0}, Eigen::Vector3f(1, -1e-6f, 0).normalized()});  // leaves the face plane outwards
  rays.set(5, Ray{{-3, -1, 0.5f}, Eigen::Vector3f(1, -1e-6f, 1e-7f).normalized()});
  const Eigen::Vector3f bg(0.3f, 0.2f, 0.1f);
  Pipeline p = render_constant(rays, box, 50.0f, 0.0f, 32, opts(kDefaultTransmittanceStop, bg));
  EXPECT_EQ(p.samples.n_samples(), 0);
  for (int r = 0; r < 6; ++r) {
    for (int c = 0; c < 3; ++c) EXPECT_EQ(p.result.rgb[3 * r + c], bg[c]) << r;
    EXPECT_EQ(p.result.opacity[r], 0.0f);
    EXPECT_EQ(p.result.depth[r], kNoDepth);
  }
  expect_outputs_finite(p.result);
}

// Case 13: camera inside the AABB: integration starts at max(near, 0); constant sigma gives 1 - exp(-sigma L).
TEST(StiffSuite, Case13CameraInsideTheBox) {
  const Eigen::AlignedBox3f box(Eigen::Vector3f(-1, -1, -1), Eigen::Vector3f(1, 1, 1));
  RayBatch rays;
  rays.resize(2);
  rays.set(0, Ray{{0.25f, 0, 0}, {1, 0, 0}});                          // L = 0.75 - near
  rays.set(1, Ray{{0, 0, 0}, Eigen::Vector3f(1, 1, 1).normalized()});  // L = sqrt(3) - near
  for (float near : {0.0f, 0.1f}) {
    Pipeline p = render_constant(rays, box, 1.5f, near, 64, opts(0.0f));
    EXPECT_FLOAT_EQ(p.samples.t0[0], near);
    EXPECT_NEAR(p.result.opacity[0], 1 - std::exp(-1.5 * (0.75 - near)), 1e-6);
    EXPECT_NEAR(p.result.opacity[1], 1 - std::exp(-1.5 * (std::sqrt(3.0) - near)), 1e-6);
    expect_outputs_finite(p.result);
  }
}

// Case 14: every ray misses: finite loss, and no optimiser step (nothing to step on).
TEST(StiffSuite, Case14AllRaysMissFiniteLossNoStep) {
  const Eigen::AlignedBox3f box(Eigen::Vector3f(-1, -1, -1), Eigen::Vector3f(1, 1, 1));
  RayBatch rays;
  rays.resize(64);
  for (int i = 0; i < 64; ++i) rays.set(i, Ray{{-3, 2.0f + 0.01f * i, 0}, {1, 0, 0}});
  const Eigen::Vector3f bg(1, 1, 1);
  Pipeline p = render_constant(rays, box, 10.0f, 0.0f, 16, opts(kDefaultTransmittanceStop, bg));
  ASSERT_EQ(p.samples.n_samples(), 0);
  EXPECT_FALSE(batch_has_samples(p.samples.view()));
  // L2 loss against some target, and its gradient: finite, and the backward has nothing to write.
  double loss = 0;
  std::vector<float> g(p.result.rgb.size());
  for (size_t i = 0; i < g.size(); ++i) {
    const double diff = p.result.rgb[i] - 0.5;
    loss += diff * diff / double(g.size());
    g[i] = float(2 * diff / double(g.size()));
  }
  EXPECT_TRUE(std::isfinite(loss));
  EXPECT_NEAR(loss, 0.25, 1e-12);
  std::vector<float> d_sigma, d_rgb;
  composite_backward(p.samples.view(), p.sigma.data(), p.rgb.data(), opts(kDefaultTransmittanceStop, bg), g.data(),
                     nullptr, nullptr, d_sigma.data(),
                     d_rgb.data());  // zero samples: must not touch the (null) outputs
  // An empty batch (zero rays) is equally defined.
  SampleBuffer empty = sample_stratified({}, StratifiedOptions{});
  EXPECT_EQ(empty.n_rays(), 0);
  EXPECT_FALSE(batch_has_samples(empty.view()));
  CompositeResult r = composite(empty.view(), nullptr, nullptr, opts());
  EXPECT_TRUE(r.rgb.empty());
}

// Case 15: density pre-activation 1e4: alpha 1 forward, bounded backward factor.
TEST(StiffSuite, Case15HugePreActivation) {
  const float x = 1e4f;
  const float sigma = density_activation(x);
  EXPECT_TRUE(std::isfinite(sigma));
  const float factor = density_activation_grad(x);
  EXPECT_TRUE(std::isfinite(factor));
  EXPECT_FLOAT_EQ(factor, std::exp(15.0f));
  EXPECT_FLOAT_EQ(density_activation_grad(-1e4f), std::exp(-15.0f));
  EXPECT_FLOAT_EQ(density_activation(0.5f), std::exp(0.5f));
  Batch b;
  b.add(0.0f, 0.01f, 0.5f);
  b.add(0.01f, 0.02f, sigma, 0.7f, 0.2f, 0.1f);
  b.add(0.02f, 0.03f, 2.0f);
  b.end_ray();
  CompositeResult r = composite(b.view(), b.sigma.data(), b.rgb.data(), opts(), true);
  expect_outputs_finite(r);
  EXPECT_EQ(r.opacity[0], 1.0f);
  EXPECT_NEAR(r.weights[1], std::exp(-0.005), 1e-7);  // alpha = 1: takes all remaining transmittance
  Grads g = backward(b, opts(), {1, 1, 1});
  expect_all_finite(g.d_sigma, "d_sigma");
  // Chain rule to the pre-activation: bounded.
  const float d_x = g.d_sigma[1] * factor;
  EXPECT_TRUE(std::isfinite(d_x));
}

// Case 16: a 1x1 image: one ray, through the principal point; PSNR is defined at MSE = 0.
TEST(StiffSuite, Case16OnePixelImage) {
  Intrinsics in;
  in.width = in.height = 1;
  in.fx = in.fy = 1.0;
  in.cx = in.cy = 0.5;
  Pose c2w = Pose::Identity();
  c2w.col(3) = Eigen::Vector3d(0, 0, 3);  // looks down -z at the origin
  RayBatch rays = image_rays(in, c2w);
  ASSERT_EQ(rays.size(), 1);
  EXPECT_EQ(rays.direction(0), Eigen::Vector3f(0, 0, -1));  // exactly the principal ray
  auto field =
      make_gaussian_field("g", Eigen::AlignedBox3d(Eigen::Vector3d::Constant(-1), Eigen::Vector3d::Constant(1)),
                          Eigen::Vector3d::Zero(), 0.2, 5.0, Eigen::Vector3d(1, 0, 0));
  std::vector<RayInterval> iv = intersect_aabb(rays, field->bounds());
  SampleBuffer s = sample_stratified(iv, StratifiedOptions{256, false, 0});
  std::vector<float> pos = s.positions(rays.origins.data(), rays.directions.data());
  std::vector<float> sigma(size_t(s.n_samples())), rgb(size_t(s.n_samples()) * 3);
  for (int64_t i = 0; i < s.n_samples(); ++i) {
    Eigen::Map<const Eigen::Vector3f> p(&pos[size_t(i) * 3]);
    sigma[size_t(i)] = field->density(p);
    Eigen::Map<Eigen::Vector3f> dst(&rgb[size_t(i) * 3]);
    dst = field->colour(p);
  }
  CompositeResult r = composite(s.view(), sigma.data(), rgb.data(), opts(kDefaultTransmittanceStop, {1, 1, 1}));
  expect_outputs_finite(r);
  ImageF img(1, 1, 3);
  for (int c = 0; c < 3; ++c) img.data[c] = r.rgb[c];
  const double mse = image_mse(img, img);
  EXPECT_EQ(mse, 0.0);
  const double psnr = psnr_from_mse(mse);  // core/image/metrics.h: +inf at MSE = 0, documented
  EXPECT_FALSE(std::isnan(psnr));
  EXPECT_GT(psnr, 100.0);
}

// Case 17: homogeneous cube and Gaussian blob match their closed forms within 1e-4.
TEST(StiffSuite, Case17ClosedForms) {
  const Eigen::AlignedBox3d scene(Eigen::Vector3d::Constant(-1), Eigen::Vector3d::Constant(1));
  AffineColour grey;
  grey.c0 = Eigen::Vector3d(0.8, 0.3, 0.1);
  std::vector<std::unique_ptr<AnalyticField>> fields;
  fields.push_back(make_box_field("cube", scene,
                                  Eigen::AlignedBox3d(Eigen::Vector3d::Constant(-0.5), Eigen::Vector3d::Constant(0.5)),
                                  3.0, grey, scene));
  fields.push_back(
      make_gaussian_field("blob", scene, Eigen::Vector3d(0.1, 0, -0.1), 0.25, 8.0, Eigen::Vector3d(0.8, 0.3, 0.1)));
  std::mt19937_64 rng(17);
  std::uniform_real_distribution<float> u(-0.6f, 0.6f);
  for (const auto& f : fields) {
    SCOPED_TRACE(f->name());
    RayBatch rays;
    rays.resize(200);
    for (int i = 0; i < 200; ++i) {
      Eigen::Vector3f o(u(rng), u(rng), 4.0f), target(u(rng), u(rng), u(rng));
      rays.set(i, Ray{o, (target - o).normalized()});
    }
    const Eigen::AlignedBox3f inner =
        f->name() == "cube" ? Eigen::AlignedBox3f(Eigen::Vector3f::Constant(-0.5f), Eigen::Vector3f::Constant(0.5f))
                            : f->bounds();
    // The cube is integrated over exactly its own extent (one constant segment per sample is
    // exact); the blob needs enough midpoint samples (error ~ h^2).
    std::vector<RayInterval> iv = intersect_aabb(rays, inner);
    SampleBuffer s = sample_stratified(iv, StratifiedOptions{f->name() == "cube" ? 4 : 2048, false, 0});
    std::vector<float> pos = s.positions(rays.origins.data(), rays.directions.data());
    std::vector<float> sigma(size_t(s.n_samples())), rgb(size_t(s.n_samples()) * 3);
    for (int64_t i = 0; i < s.n_samples(); ++i) {
      Eigen::Map<const Eigen::Vector3f> p(&pos[size_t(i) * 3]);
      sigma[size_t(i)] = f->name() == "cube" ? 3.0f : f->density(p);
      Eigen::Map<Eigen::Vector3f> dst(&rgb[size_t(i) * 3]);
      dst = f->colour(p);
    }
    const Eigen::Vector3f bg(0.1f, 0.2f, 0.9f);
    CompositeResult r = composite(s.view(), sigma.data(), rgb.data(), opts(0.0f, bg));
    expect_outputs_finite(r);
    int hits = 0;
    const std::vector<RayInterval> whole = intersect_aabb(rays, f->bounds());
    for (int i = 0; i < 200; ++i) {
      Eigen::Vector3d rgb_ref;
      double op_ref;
      const RayInterval w = whole[size_t(i)];
      f->exact(rays.origin(i).cast<double>(), rays.direction(i).cast<double>(), w.t_near, w.t_far, bg.cast<double>(),
               &rgb_ref, &op_ref);
      if (op_ref > 0.1) ++hits;
      EXPECT_NEAR(r.opacity[size_t(i)], op_ref, 1e-4);
      for (int c = 0; c < 3; ++c) EXPECT_NEAR(r.rgb[size_t(i) * 3 + c], rgb_ref[c], 1e-4);
    }
    EXPECT_GT(hits, 50);
  }
}

}  // namespace
}  // namespace pleno
