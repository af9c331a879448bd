#include "core/nn/loss.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

#include "core/util/error.h"
#include "core/util/thread_pool.h"

namespace pleno {
namespace {

TEST(Loss, L2ClosedForm) {
  std::vector<float> p = {1, 2, 3, 4}, t = {0, 2, 5, 3.5f}, d(4);
  const double l = l2_loss(p.data(), t.data(), 4, d.data());
  EXPECT_DOUBLE_EQ(l, (1.0 + 0 + 4 + 0.25) / 4);
  EXPECT_FLOAT_EQ(d[0], 2 * 1.0f / 4);
  EXPECT_FLOAT_EQ(d[1], 0);
  EXPECT_FLOAT_EQ(d[2], 2 * -2.0f / 4);
  EXPECT_FLOAT_EQ(d[3], 2 * 0.5f / 4);
  EXPECT_DOUBLE_EQ(mse(p.data(), t.data(), 4), l);
}

TEST(Loss, HuberClosedFormBothBranches) {
  const float delta = 0.5f;
  std::vector<float> p = {0.2f, 2.0f, -1.0f}, t = {0, 0, 0}, d(3);
  const double l = huber_loss(p.data(), t.data(), 3, delta, d.data());
  const double expect = (0.5 * 0.2 * 0.2 + 0.5 * (2.0 - 0.25) + 0.5 * (1.0 - 0.25)) / 3;
  EXPECT_NEAR(l, expect, 1e-7);
  EXPECT_FLOAT_EQ(d[0], 0.2f / 3);
  EXPECT_FLOAT_EQ(d[1], 0.5f / 3);
  EXPECT_FLOAT_EQ(d[2], -0.5f / 3);
}

TEST(Loss, GradientsMatchFiniteDifferences) {
  std::mt19937 rng(1);
  std::uniform_real_distribution<float> u(-1, 1);
  const int n = 50;
  std::vector<float> p(n), t(n), d(n);
  for (int i = 0; i < n; ++i) p[i] = u(rng), t[i] = u(rng);
  for (LossConfig cfg : {LossConfig{LossType::kL2, 0}, LossConfig{LossType::kHuber, 0.3f}}) {
    compute_loss(cfg, p.data(), t.data(), n, d.data());
    for (int i = 0; i < n; ++i) {
      std::vector<float> q = p;
      const float h = 1e-3f;
      q[i] = p[i] + h;
      const double lp = compute_loss(cfg, q.data(), t.data(), n, nullptr);
      q[i] = p[i] - h;
      const double lm = compute_loss(cfg, q.data(), t.data(), n, nullptr);
      EXPECT_NEAR(d[i], (lp - lm) / (2 * h), 1e-4) << i;
    }
  }
}

TEST(Loss, ValueIndependentOfThreadCount) {
  const int64_t n = 1 << 20;
  std::vector<float> p(n), t(n, 0.25f);
  std::mt19937 rng(2);
  std::uniform_real_distribution<float> u(0, 1);
  for (auto& v : p) v = u(rng);
  ThreadPool::set_global_threads(1);
  const double a = l2_loss(p.data(), t.data(), n, nullptr);
  ThreadPool::set_global_threads(2);
  const double b = l2_loss(p.data(), t.data(), n, nullptr);
  ThreadPool::set_global_threads(0);
  EXPECT_EQ(a, b);
}

TEST(Loss, ConfigFromJson) {
  EXPECT_EQ(loss_config_from_json({{"type", "l2"}}).type, LossType::kL2);
  LossConfig h = loss_config_from_json({{"type", "huber"}, {"delta", 0.2}});
  EXPECT_EQ(h.type, LossType::kHuber);
  EXPECT_FLOAT_EQ(h.huber_delta, 0.2f);
  EXPECT_THROW(loss_config_from_json({{"type", "l1"}}), Error);
  EXPECT_THROW(loss_config_from_json({{"type", "huber"}, {"delta", -1}}), Error);
}

}  // namespace
}  // namespace pleno
