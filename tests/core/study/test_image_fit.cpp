// The image-fitting loop on generated images (no ../shared data): PSNR rises, positional
// encoding beats raw coordinates on a high-frequency pattern, results are deterministic.
#include "core/study/image_fit.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>

#include "core/util/error.h"
#include "core/util/thread_pool.h"

namespace pleno {
namespace {

// Stripes and rings of a few pixels' period: raw (x, y) with a small ReLU net cannot follow
// them; sin/cos features at 2^k octaves can.
ImageF high_frequency_image(int w, int h) {
  ImageF img(w, h, 3);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const float u = (x + 0.5f) / w, v = (y + 0.5f) / h;
      img.at(x, y, 0) = 0.5f + 0.45f * std::sin(2 * 3.14159265f * 8 * u);
      img.at(x, y, 1) = 0.5f + 0.45f * std::cos(2 * 3.14159265f * 6 * v);
      img.at(x, y, 2) = 0.5f + 0.45f * std::sin(2 * 3.14159265f * 5 * (u + v));
    }
  return img;
}

double fit_psnr(FitEncoding e, int iters, uint64_t seed = 0, int64_t batch = 0) {
  ImageFitConfig c;
  c.encoding = e;
  c.hidden = 32;
  c.layers = 2;
  c.lr = 1e-2f;
  c.pe_octaves = 5;
  c.batch = batch;
  c.seed = seed;
  ImageFitter f(high_frequency_image(48, 40), c);
  for (int i = 0; i < iters; ++i) f.step();
  return f.evaluate_psnr();
}

TEST(ImageFit, PsnrIncreasesWithTraining) {
  ImageFitConfig c;
  c.hidden = 32;
  c.layers = 2;
  c.lr = 1e-2f;
  ImageFitter f(high_frequency_image(48, 40), c);
  const double p0 = f.evaluate_psnr();
  ImageFitStepResult first = f.step();
  for (int i = 0; i < 150; ++i) f.step();
  const double p1 = f.evaluate_psnr();
  EXPECT_GT(p1, p0 + 5.0);
  EXPECT_EQ(f.iteration(), 151);
  EXPECT_GT(f.train_seconds(), 0.0);
  // Full batch: the first step's PSNR is the untrained model's whole-image PSNR.
  EXPECT_NEAR(first.batch_psnr, p0, 1e-3);
}

TEST(ImageFit, PositionalEncodingBeatsRawCoordinates) {
  const double none = fit_psnr(FitEncoding::kNone, 300);
  const double pe = fit_psnr(FitEncoding::kFrequency, 300);
  EXPECT_GT(pe, none + 6.0) << "none " << none << " pe " << pe;
  EXPECT_GT(pe, 25.0);
}

TEST(ImageFit, HashGridFits) {
  ImageFitConfig c;
  c.encoding = FitEncoding::kHashGrid;
  c.hash_levels = 8;
  c.hash_log2_size = 12;
  c.hidden = 16;
  c.layers = 1;
  c.batch = 512;
  ImageFitter f(high_frequency_image(48, 40), c);
  const double p0 = f.evaluate_psnr();
  for (int i = 0; i < 150; ++i) f.step();
  EXPECT_GT(f.evaluate_psnr(), p0 + 8.0);
}

TEST(ImageFit, DeterministicGivenSeedAndThreads) {
  ThreadPool::set_global_threads(2);
  const double a = fit_psnr(FitEncoding::kFrequency, 20, 3, 700);
  const double b = fit_psnr(FitEncoding::kFrequency, 20, 3, 700);
  const double c = fit_psnr(FitEncoding::kFrequency, 20, 4, 700);
  ThreadPool::set_global_threads(0);
  EXPECT_EQ(a, b);
  EXPECT_NE(a, c);
}

TEST(ImageFit, HdrTargetsAreNormalisedByTheirMaximum) {
  ImageF img(2, 1, 1);
  img.data = {0.5f, 4.0f};
  float s = 0;
  ImageF t = rgb_target_for_fit(img, &s);
  EXPECT_EQ(s, 4.0f);
  ASSERT_EQ(t.channels, 3);
  EXPECT_FLOAT_EQ(t.at(0, 0, 2), 0.125f);
  EXPECT_FLOAT_EQ(t.at(1, 0, 0), 1.0f);
  EXPECT_THROW(fit_encoding_from_string("fourier"), Error);
}

}  // namespace
}  // namespace pleno
