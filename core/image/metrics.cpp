#include "core/image/metrics.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "core/util/error.h"

namespace pleno {

double psnr_from_mse(double m, double peak) {
  if (std::isnan(m) || m < 0) return std::numeric_limits<double>::quiet_NaN();
  if (m == 0) return std::numeric_limits<double>::infinity();
  return 10.0 * std::log10(peak * peak / m);
}

double psnr_for_report(double psnr_db) {
  if (std::isnan(psnr_db)) return psnr_db;
  return std::min(psnr_db, 100.0);
}

namespace {
void check_same(const ImageF& a, const ImageF& b) {
  if (a.width != b.width || a.height != b.height || a.channels < 3 || b.channels < 3)
    throw Error("metrics: expected two RGB(A) images of the same size");
}
}  // namespace

double image_mse(const ImageF& a, const ImageF& b) {
  check_same(a, b);
  double sum = 0;
  const size_t n = a.pixel_count();
  for (size_t i = 0; i < n; ++i)
    for (int c = 0; c < 3; ++c) {
      double d = double(a.data[i * a.channels + c]) - double(b.data[i * b.channels + c]);
      sum += d * d;
    }
  return sum / (3.0 * double(n));
}

double image_ssim(const ImageF& a, const ImageF& b) {
  check_same(a, b);
  const int w = a.width, h = a.height;
  const int size = std::min({11, w, h});
  const double sigma = 1.5;
  std::vector<double> kernel(size);
  double ksum = 0;
  for (int i = 0; i < size; ++i) {
    double x = i - (size - 1) / 2.0;
    kernel[i] = std::exp(-0.5 * x * x / (sigma * sigma));
    ksum += kernel[i];
  }
  for (auto& k : kernel) k /= ksum;
  const int ow = w - size + 1, oh = h - size + 1;
  const double c1 = 0.01 * 0.01, c2 = 0.03 * 0.03;

  // Separable valid-mode filter of a [h, w] plane.
  auto filter = [&](const std::vector<double>& in) {
    std::vector<double> tmp(size_t(h) * ow), out(size_t(oh) * ow);
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < ow; ++x) {
        double s = 0;
        for (int k = 0; k < size; ++k) s += kernel[k] * in[size_t(y) * w + x + k];
        tmp[size_t(y) * ow + x] = s;
      }
    for (int y = 0; y < oh; ++y)
      for (int x = 0; x < ow; ++x) {
        double s = 0;
        for (int k = 0; k < size; ++k) s += kernel[k] * tmp[size_t(y + k) * ow + x];
        out[size_t(y) * ow + x] = s;
      }
    return out;
  };

  double total = 0;
  const size_t n = size_t(w) * h;
  for (int c = 0; c < 3; ++c) {
    std::vector<double> x(n), y(n), xx(n), yy(n), xy(n);
    for (size_t i = 0; i < n; ++i) {
      x[i] = a.data[i * a.channels + c];
      y[i] = b.data[i * b.channels + c];
      xx[i] = x[i] * x[i];
      yy[i] = y[i] * y[i];
      xy[i] = x[i] * y[i];
    }
    std::vector<double> mx = filter(x), my = filter(y), sxx = filter(xx), syy = filter(yy), sxy = filter(xy);
    double sum = 0;
    for (size_t i = 0; i < mx.size(); ++i) {
      const double vx = std::max(0.0, sxx[i] - mx[i] * mx[i]);
      const double vy = std::max(0.0, syy[i] - my[i] * my[i]);
      const double cov = sxy[i] - mx[i] * my[i];
      const double num = (2 * mx[i] * my[i] + c1) * (2 * cov + c2);
      const double den = (mx[i] * mx[i] + my[i] * my[i] + c1) * (vx + vy + c2);
      sum += num / den;
    }
    total += sum / double(mx.size());
  }
  return total / 3.0;
}

ImageF composite_on(const ImageF& rgba, float r, float g, float b) {
  ImageF out(rgba.width, rgba.height, 3);
  const float bg[3] = {r, g, b};
  const size_t n = rgba.pixel_count();
  for (size_t i = 0; i < n; ++i) {
    const float a = rgba.channels == 4 ? rgba.data[i * 4 + 3] : 1.0f;
    for (int c = 0; c < 3; ++c) out.data[i * 3 + c] = rgba.data[i * rgba.channels + c] * a + bg[c] * (1.0f - a);
  }
  return out;
}

}  // namespace pleno
