#include "core/nn/optimizer.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <random>

#include "core/util/error.h"
#include "core/util/thread_pool.h"

namespace pleno {
namespace {

TEST(Adam, FirstTwoStepsMatchHandComputation) {
  AdamConfig c;
  c.lr = 0.1f;
  c.beta1 = 0.9f;
  c.beta2 = 0.99f;
  c.eps = 1e-8f;
  Adam adam(2, {}, c);
  std::vector<float> p = {1.0f, -2.0f};
  std::vector<float> g1 = {0.5f, -4.0f}, g2 = {-1.0f, 2.0f};
  ASSERT_TRUE(adam.step(p.data(), g1.data()));
  // Step 1: m_hat = g, v_hat = g^2 -> p -= lr * sign(g) (up to eps).
  EXPECT_NEAR(p[0], 1.0 - 0.1, 1e-6);
  EXPECT_NEAR(p[1], -2.0 + 0.1, 1e-6);
  ASSERT_TRUE(adam.step(p.data(), g2.data()));
  for (int i = 0; i < 2; ++i) {
    const double m = 0.9 * (0.1 * g1[i]) + 0.1 * g2[i];
    const double v = 0.99 * (0.01 * g1[i] * g1[i]) + 0.01 * g2[i] * g2[i];
    const double mh = m / (1 - 0.81), vh = v / (1 - 0.9801);
    const double p1 = (i == 0 ? 0.9 : -1.9);
    EXPECT_NEAR(p[i], p1 - 0.1 * mh / (std::sqrt(vh) + 1e-8), 1e-6) << i;
  }
  EXPECT_EQ(adam.steps(), 2);
}

TEST(Adam, WeightDecayOnlyOnDecayGroups) {
  AdamConfig c;
  c.lr = 0.01f;
  c.weight_decay = 0.5f;
  Adam adam(4, {ParamGroup{0, 2, true, false, "w"}, ParamGroup{2, 2, false, false, "b"}}, c);
  std::vector<float> p = {1, 1, 1, 1}, g = {0, 0, 0, 0};
  adam.step(p.data(), g.data());
  // Decayed entries see g = 0.5 * p > 0 and move down by lr; the others have zero gradient and
  // (dense group) m = v = 0 -> no move.
  EXPECT_NEAR(p[0], 0.99f, 1e-6);
  EXPECT_NEAR(p[1], 0.99f, 1e-6);
  EXPECT_EQ(p[2], 1.0f);
  EXPECT_EQ(p[3], 1.0f);
}

TEST(Adam, SparseGroupSkipsZeroGradientEntriesAndKeepsOwnStepCount) {
  AdamConfig c;
  c.lr = 0.1f;
  c.eps = 1e-12f;
  Adam adam(3, {ParamGroup{0, 2, false, true, "table"}}, c);
  std::vector<float> p = {0, 0, 0};
  std::vector<float> g_a = {1.0f, 0.0f, 1.0f};
  for (int k = 0; k < 5; ++k) ASSERT_TRUE(adam.step(p.data(), g_a.data()));
  EXPECT_EQ(p[1], 0.0f);  // never touched: unchanged
  EXPECT_EQ(adam.first_moment()[1], 0.0f);
  EXPECT_EQ(adam.second_moment()[1], 0.0f);
  EXPECT_EQ(adam.sparse_row_steps()[0], 5u);
  EXPECT_EQ(adam.sparse_row_steps()[1], 0u);
  // Dense entry 2 with zero gradient keeps decaying its moments and moving.
  std::vector<float> g_b = {0.0f, 1.0f, 0.0f};
  const float p0 = p[0], m0 = adam.first_moment()[0], v0 = adam.second_moment()[0];
  const float p2 = p[2], m2 = adam.first_moment()[2];
  ASSERT_TRUE(adam.step(p.data(), g_b.data()));
  EXPECT_EQ(p[0], p0);
  EXPECT_EQ(adam.first_moment()[0], m0);
  EXPECT_EQ(adam.second_moment()[0], v0);
  EXPECT_NE(p[2], p2);
  EXPECT_NEAR(adam.first_moment()[2], 0.9f * m2, 1e-7);
  // Entry 1's first update uses ITS step 1: exactly lr * sign(g).
  EXPECT_NEAR(p[1], -0.1f, 1e-6);
  EXPECT_EQ(adam.sparse_row_steps()[1], 1u);
}

// Rows of a sparse group share a step counter: it counts the steps that touched any entry of
// the row, an entry with zero gradient is still left alone, and a row first touched late gets
// its first update as at step 1.
TEST(Adam, SparseRowsShareOneStepCounter) {
  AdamConfig c;
  c.lr = 0.1f;
  c.eps = 1e-12f;
  ParamGroup table{0, 6, false, true, "table", 3};  // two rows of three
  Adam adam(6, {table}, c);
  ASSERT_EQ(adam.sparse_row_steps().size(), 2u);
  EXPECT_EQ(adam.sparse_entry_count(), 6u);
  std::vector<float> p(6, 0.0f);
  const std::vector<float> g_a = {1.0f, 0.0f, -2.0f, 0.0f, 0.0f, 0.0f};
  for (int k = 0; k < 4; ++k) ASSERT_TRUE(adam.step(p.data(), g_a.data()));
  EXPECT_EQ(adam.sparse_row_steps()[0], 4u);
  EXPECT_EQ(adam.sparse_row_steps()[1], 0u);
  EXPECT_EQ(p[1], 0.0f);  // zero gradient in a touched row: unchanged
  EXPECT_EQ(adam.first_moment()[1], 0.0f);
  for (int i = 3; i < 6; ++i) EXPECT_EQ(p[i], 0.0f);
  // Row 1's first step, at global step 5: exactly lr * sign(g) for its touched entries.
  const std::vector<float> g_b = {0.0f, 0.0f, 0.0f, 0.5f, 0.0f, -3.0f};
  ASSERT_TRUE(adam.step(p.data(), g_b.data()));
  EXPECT_NEAR(p[3], -0.1f, 1e-6);
  EXPECT_EQ(p[4], 0.0f);
  EXPECT_NEAR(p[5], 0.1f, 1e-6);
  EXPECT_EQ(adam.sparse_row_steps()[0], 4u);
  EXPECT_EQ(adam.sparse_row_steps()[1], 1u);
  // A group that is not whole rows is refused, naming the group.
  try {
    Adam bad(5, {ParamGroup{0, 5, false, true, "odd", 2}}, c);
    FAIL() << "5 entries in rows of 2 accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("odd"), std::string::npos) << e.what();
  }
}

// step_and_clear makes the same update as step and leaves the gradient all zero, also when it
// refuses a non-finite gradient.
TEST(Adam, StepAndClearUpdatesAsStepAndClearsTheGradient) {
  const size_t n = 100000;
  std::vector<ParamGroup> groups = {ParamGroup{0, n / 2, true, false, "w"}, ParamGroup{n / 2, n / 2, false, true, "t", 4}};
  AdamConfig c;
  c.weight_decay = 1e-3f;
  Adam a(n, groups, c), b(n, groups, c);
  std::vector<float> pa(n, 0.5f), pb(n, 0.5f), g(n);
  std::mt19937 rng(9);
  std::uniform_real_distribution<float> u(-1, 1);
  for (int s = 0; s < 3; ++s) {
    for (size_t i = 0; i < n; ++i) g[i] = (i / 4) % 3 == 0 ? 0.0f : u(rng);
    std::vector<float> gb = g;
    ASSERT_TRUE(a.step(pa.data(), g.data()));
    ASSERT_TRUE(b.step_and_clear(pb.data(), gb.data()));
    EXPECT_EQ(0, std::memcmp(pa.data(), pb.data(), n * sizeof(float)));
    EXPECT_TRUE(std::all_of(gb.begin(), gb.end(), [](float x) { return x == 0.0f; }));
    if (s == 0) {
      // A row's first update moves each touched entry by exactly lr against its gradient's sign;
      // untouched rows keep 0.5.
      for (size_t i = n / 2; i < n; ++i)
        ASSERT_NEAR(pa[i], g[i] == 0.0f ? 0.5f : 0.5f - 0.01f * (g[i] > 0 ? 1.0f : -1.0f), 1e-6f) << i;
    }
  }
  EXPECT_EQ(a.sparse_row_steps(), b.sparse_row_steps());
  std::vector<float> bad(n, 1.0f);
  bad[n - 3] = std::numeric_limits<float>::quiet_NaN();
  const std::vector<float> before = pb;
  EXPECT_FALSE(b.step_and_clear(pb.data(), bad.data()));
  EXPECT_EQ(pb, before);
  EXPECT_TRUE(std::all_of(bad.begin(), bad.end(), [](float x) { return x == 0.0f; }));
}

// Sparse rows of every width (the vector path takes 16 / row rows at a time, the scalar one
// rows of 3) follow a plain per-row Adam: a row counts a step when any entry has a gradient, an
// entry without one is left alone, and the last partial vector of rows is updated like the rest.
TEST(Adam, SparseRowsOfAnyWidthFollowThePerRowReference) {
  for (int row : {1, 2, 3, 4, 8}) {
    SCOPED_TRACE(row);
    const size_t rows = 1001, n = rows * size_t(row);
    AdamConfig c;
    Adam adam(n, {ParamGroup{0, n, false, true, "t", row}}, c);
    std::vector<float> p(n, 0.5f), ref(n, 0.5f), m(n, 0.0f), v(n, 0.0f), g(n);
    std::vector<uint32_t> steps(rows, 0);
    std::mt19937 rng(11 + row);
    std::uniform_real_distribution<float> u(-1, 1);
    for (int s = 0; s < 4; ++s) {
      for (size_t i = 0; i < n; ++i) {
        const size_t r = i / size_t(row);
        g[i] = (r * 7 + size_t(s)) % 5 == 0 || i % 7 == 3 ? 0.0f : u(rng);
      }
      for (size_t r = 0; r < rows; ++r) {
        bool touched = false;
        for (int k = 0; k < row; ++k) touched |= g[r * size_t(row) + size_t(k)] != 0.0f;
        if (!touched) continue;
        const uint32_t t = ++steps[r];
        for (int k = 0; k < row; ++k) {
          const size_t i = r * size_t(row) + size_t(k);
          if (g[i] == 0.0f) continue;
          m[i] = c.beta1 * m[i] + (1 - c.beta1) * g[i];
          v[i] = c.beta2 * v[i] + (1 - c.beta2) * g[i] * g[i];
          const double mh = m[i] / (1 - std::pow(double(c.beta1), t)), vh = v[i] / (1 - std::pow(double(c.beta2), t));
          ref[i] -= float(c.lr * mh / (std::sqrt(vh) + c.eps));
        }
      }
      std::vector<float> gc = g;
      ASSERT_TRUE(adam.step_and_clear(p.data(), gc.data()));
      ASSERT_TRUE(std::all_of(gc.begin(), gc.end(), [](float x) { return x == 0.0f; }));
    }
    EXPECT_EQ(adam.sparse_row_steps(), steps);
    for (size_t i = 0; i < n; ++i) ASSERT_NEAR(p[i], ref[i], 2e-6f) << "entry " << i;
  }
}

// Late in training most rows' counters are past the bias correction (1 / (1 - beta^t) is 1 in
// float) and the update skips computing it. A row must then get exactly what the full formula
// gives it: in `b` every block of four rows (16 entries, one vector) also holds a new row, which
// makes the whole block take the full formula; the other rows must come out bit for bit as in `a`.
TEST(Adam, RowsPastTheBiasCorrectionGetTheFullFormulasResult) {
  const int row = 4;
  const size_t blocks = 512, rows = blocks * 4, n = rows * size_t(row);
  Adam a(n, {ParamGroup{0, n, false, true, "t", row}}, AdamConfig{});
  Adam b(n, {ParamGroup{0, n, false, true, "t", row}}, AdamConfig{});
  std::mt19937 rng(5);
  std::uniform_int_distribution<uint32_t> age(200, 3000);  // both sides of beta2 = 0.99's ~1,800
  std::uniform_real_distribution<float> u(-1, 1), pos(0.0f, 1e-3f);
  std::vector<uint32_t> ca(rows), cb(rows);
  std::vector<float> p(n), m(n), v(n), g(n);
  for (size_t k = 0; k < blocks; ++k) {
    const uint32_t base = age(rng);
    for (size_t r = 4 * k; r < 4 * k + 4; ++r) ca[r] = cb[r] = base + uint32_t(r % 4);
    cb[4 * k] = 1;
  }
  for (size_t i = 0; i < n; ++i) {
    p[i] = u(rng);
    m[i] = 1e-2f * u(rng);
    v[i] = pos(rng);
    g[i] = i % 5 == 2 ? 0.0f : u(rng);
  }
  a.set_state(4000, 0, m, v, ca);
  b.set_state(4000, 0, m, v, cb);
  std::vector<float> pa = p, pb = p;
  ASSERT_TRUE(a.step(pa.data(), g.data()));
  ASSERT_TRUE(b.step(pb.data(), g.data()));
  size_t checked_mature = 0;
  for (size_t r = 0; r < rows; ++r) {
    if (r % 4 == 0) continue;
    checked_mature += ca[r] + 1 > 1900;
    for (size_t i = r * row; i < (r + 1) * row; ++i) {
      ASSERT_EQ(pa[i], pb[i]) << "row " << r << " (count " << ca[r] << ")";
      // and both follow the double-precision reference
      const AdamConfig c;
      const double t = double(ca[r]) + 1, gi = g[i];
      const double mi = c.beta1 * m[i] + (1 - c.beta1) * gi, vi = c.beta2 * v[i] + (1 - c.beta2) * gi * gi;
      const double want = gi == 0 ? p[i]
                                  : p[i] - c.lr * (mi / (1 - std::pow(double(c.beta1), t))) /
                                               (std::sqrt(vi / (1 - std::pow(double(c.beta2), t))) + c.eps);
      ASSERT_NEAR(pa[i], want, 2e-6) << "row " << r;
    }
  }
  EXPECT_GT(checked_mature, rows / 4);  // the comparison covered rows past the correction
}

// Snapshots written before row counters hold one counter an entry: each row takes its largest.
TEST(Adam, EntryCountersFromOlderSnapshotsBecomeRowCounters) {
  Adam adam(8, {ParamGroup{0, 2, true, false, "w"}, ParamGroup{2, 6, false, true, "t", 2}}, AdamConfig{});
  std::vector<float> m(8, 0.0f), v(8, 0.0f);
  adam.set_state(9, 0, m, v, {3, 0, 0, 0, 7, 9});
  EXPECT_EQ(adam.sparse_row_steps(), (std::vector<uint32_t>{3, 0, 9}));
  adam.set_state(9, 0, m, v, {1, 2, 3});
  EXPECT_EQ(adam.sparse_row_steps(), (std::vector<uint32_t>{1, 2, 3}));
  EXPECT_THROW(adam.set_state(9, 0, m, v, {1, 2}), Error);
  EXPECT_THROW(adam.set_state(2, 0, m, v, {1, 2, 3}), Error);  // a row counted more steps than were taken
}

TEST(Adam, NonFiniteGradientSkipsTheWholeStep) {
  Adam adam(3, {}, AdamConfig{});
  std::vector<float> p = {1, 2, 3};
  std::vector<float> good = {1, 1, 1};
  ASSERT_TRUE(adam.step(p.data(), good.data()));
  const std::vector<float> p_before = p, m_before = adam.first_moment(), v_before = adam.second_moment();
  for (float badv : {std::numeric_limits<float>::quiet_NaN(), std::numeric_limits<float>::infinity(),
                     -std::numeric_limits<float>::infinity()}) {
    std::vector<float> bad = {1, badv, 1};
    EXPECT_FALSE(adam.step(p.data(), bad.data()));
  }
  EXPECT_EQ(p, p_before);
  EXPECT_EQ(adam.first_moment(), m_before);
  EXPECT_EQ(adam.second_moment(), v_before);
  EXPECT_EQ(adam.steps(), 1);
  EXPECT_EQ(adam.skipped_steps(), 3);
  EXPECT_TRUE(adam.step(p.data(), good.data()));
  EXPECT_EQ(adam.steps(), 2);
  // Anywhere in a long gradient (the check goes a vector at a time, then entry by entry).
  const size_t n = 100003;
  Adam big(n, {ParamGroup{0, n - 3, false, true, "t", 4}}, AdamConfig{});
  std::vector<float> pb(n, 0.5f);
  for (size_t at : {size_t(0), size_t(17), size_t(50000), n - 5, n - 1}) {
    for (float badv : {std::numeric_limits<float>::quiet_NaN(), -std::numeric_limits<float>::infinity()}) {
      std::vector<float> g(n, 1e-3f);
      g[at] = badv;
      EXPECT_FALSE(big.step(pb.data(), g.data())) << at;
    }
  }
  EXPECT_EQ(big.steps(), 0);
  EXPECT_TRUE(std::all_of(pb.begin(), pb.end(), [](float x) { return x == 0.5f; }));
}

TEST(Adam, BitIdenticalForAnyThreadCountOnLargeVectors) {
  for (int row : {2, 4}) {
  SCOPED_TRACE(row);
  const size_t n = 200000;
  std::vector<float> result[3];
  int k = 0;
  for (int threads : {1, 2, 3}) {
    ThreadPool::set_global_threads(threads);
    Adam adam(n, {ParamGroup{0, n / 2, true, false, "w"}, ParamGroup{n / 2, n / 2, false, true, "t", row}},
              AdamConfig{});
    std::vector<float> p(n, 0.5f), g(n);
    std::mt19937 rng(4);
    std::uniform_real_distribution<float> u(-1, 1);
    for (int s = 0; s < 3; ++s) {
      for (size_t i = 0; i < n; ++i) g[i] = (i % 3 == 0) ? 0.0f : u(rng);
      adam.step(p.data(), g.data());
    }
    result[k++] = p;
  }
  ThreadPool::set_global_threads(0);
  EXPECT_EQ(0, std::memcmp(result[0].data(), result[1].data(), n * sizeof(float)));
  EXPECT_EQ(0, std::memcmp(result[0].data(), result[2].data(), n * sizeof(float)));
  }
}

TEST(LrSchedule, ConstantStepExponential) {
  LrSchedule s;
  EXPECT_EQ(s.factor(12345), 1.0);
  s.type = LrScheduleType::kStep;
  s.interval = 100;
  s.gamma = 0.5;
  EXPECT_EQ(s.factor(0), 1.0);
  EXPECT_EQ(s.factor(99), 1.0);
  EXPECT_EQ(s.factor(100), 0.5);
  EXPECT_EQ(s.factor(250), 0.25);
  s.start = 50;
  EXPECT_EQ(s.factor(149), 1.0);
  EXPECT_EQ(s.factor(150), 0.5);
  s.type = LrScheduleType::kExponential;
  s.start = 0;
  EXPECT_NEAR(s.factor(50), std::sqrt(0.5), 1e-12);
  EXPECT_NEAR(s.factor(200), 0.25, 1e-12);
}

TEST(Adam, ScheduleScalesTheStep) {
  AdamConfig c;
  c.lr = 0.1f;
  c.schedule.type = LrScheduleType::kStep;
  c.schedule.interval = 1;
  c.schedule.gamma = 0.5;
  Adam adam(1, {}, c);
  EXPECT_NEAR(adam.learning_rate(), 0.1, 1e-7);
  std::vector<float> p = {0}, g = {1};
  adam.step(p.data(), g.data());  // lr 0.1, update = lr
  EXPECT_NEAR(p[0], -0.1f, 1e-6);
  EXPECT_NEAR(adam.learning_rate(), 0.05, 1e-7);
  adam.step(p.data(), g.data());  // constant gradient: m_hat = v_hat^0.5 = 1 -> update = lr
  EXPECT_NEAR(p[0], -0.15f, 1e-6);
}

TEST(Adam, ConfigJsonRoundTripAndErrors) {
  AdamConfig c = adam_config_from_json(
      {{"lr", 0.02}, {"beta2", 0.999}, {"schedule", {{"type", "exponential"}, {"interval", 500}, {"gamma", 0.33}}}});
  EXPECT_FLOAT_EQ(c.lr, 0.02f);
  EXPECT_FLOAT_EQ(c.beta2, 0.999f);
  EXPECT_FLOAT_EQ(c.eps, 1e-15f);
  EXPECT_EQ(c.schedule.type, LrScheduleType::kExponential);
  AdamConfig d = adam_config_from_json(to_json(c));
  EXPECT_EQ(to_json(d), to_json(c));
  EXPECT_THROW(adam_config_from_json({{"beta1", 1.0}}), Error);
  EXPECT_THROW(adam_config_from_json({{"schedule", {{"type", "cosine"}}}}), Error);
  EXPECT_THROW(Adam(4, {ParamGroup{0, 3, false, false, "a"}, ParamGroup{2, 2, false, false, "b"}}, AdamConfig{}), Error);
}

}  // namespace
}  // namespace pleno
