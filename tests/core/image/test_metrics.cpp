#include "core/image/metrics.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

namespace pleno {
namespace {

ImageF noise_image(int w, int h, uint32_t seed) {
  ImageF img(w, h, 3);
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(0, 1);
  for (auto& v : img.data) v = u(rng);
  return img;
}

TEST(Metrics, PerfectRenderHasInfinitePsnrAndUnitSsim) {
  ImageF a = noise_image(32, 24, 1);
  EXPECT_TRUE(std::isinf(image_psnr(a, a)));
  EXPECT_DOUBLE_EQ(image_ssim(a, a), 1.0);
}

TEST(Metrics, PsnrOfAConstantOffset) {
  ImageF a(8, 8, 3, 0.5f), b(8, 8, 3, 0.6f);
  EXPECT_NEAR(image_psnr(a, b), 20.0, 1e-5);
}

TEST(Metrics, SsimFallsWithNoiseAndIsSymmetric) {
  ImageF a = noise_image(40, 40, 2);
  ImageF b = a, c = a;
  std::mt19937 rng(3);
  std::normal_distribution<float> n(0, 1);
  for (auto& v : b.data) v += 0.05f * n(rng);
  for (auto& v : c.data) v += 0.2f * n(rng);
  const double sb = image_ssim(a, b), sc = image_ssim(a, c);
  EXPECT_LT(sb, 1.0);
  EXPECT_LT(sc, sb);
  EXPECT_NEAR(image_ssim(b, a), sb, 1e-12);
}

TEST(Metrics, SsimOfConstantImagesMatchesClosedForm) {
  // Constant images: sigma terms vanish, SSIM = (2 mx my + c1) / (mx^2 + my^2 + c1).
  ImageF a(16, 16, 3, 0.2f), b(16, 16, 3, 0.4f);
  const double c1 = 1e-4;
  EXPECT_NEAR(image_ssim(a, b), (2 * 0.2 * 0.4 + c1) / (0.04 + 0.16 + c1), 1e-6);
}

TEST(Metrics, CompositeOnBackground) {
  ImageF rgba(1, 1, 4);
  rgba.data = {1.0f, 0.0f, 0.0f, 0.25f};
  ImageF c = composite_on(rgba, 1, 1, 1);
  EXPECT_FLOAT_EQ(c.data[0], 1.0f);
  EXPECT_FLOAT_EQ(c.data[1], 0.75f);
}

TEST(Psnr, DefinedAtZeroAndCapped) {
  EXPECT_NEAR(psnr_from_mse(0.01), 20.0, 1e-12);
  EXPECT_NEAR(psnr_from_mse(0.01 * 4, 2.0), 20.0, 1e-12);
  EXPECT_TRUE(std::isinf(psnr_from_mse(0.0)));
  EXPECT_GT(psnr_from_mse(0.0), 0);
  EXPECT_TRUE(std::isnan(psnr_from_mse(-1.0)));
  EXPECT_EQ(psnr_for_report(psnr_from_mse(0.0)), 100.0);
  EXPECT_EQ(psnr_for_report(25.0), 25.0);
}

}  // namespace
}  // namespace pleno
