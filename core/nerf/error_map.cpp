#include "core/nerf/error_map.h"

#include <algorithm>
#include <cmath>

namespace pleno {

ErrorMap::ErrorMap(int n_views, int res, float initial)
    : m_res(std::max(1, res)), m_values(size_t(std::max(0, n_views)) * size_t(m_res) * size_t(m_res), initial) {
  rebuild();
}

void ErrorMap::record(int32_t cell, float squared_error, float keep) {
  if (cell < 0 || size_t(cell) >= m_values.size() || !std::isfinite(squared_error)) return;
  float& v = m_values[size_t(cell)];
  v = keep * v + (1.0f - keep) * std::max(0.0f, squared_error);
}

void ErrorMap::rebuild() {
  m_cdf.resize(m_values.size());
  double acc = 0;
  for (size_t c = 0; c < m_values.size(); ++c) m_cdf[c] = acc += double(m_values[c]);
  if (!(acc > 0)) m_cdf.clear();
}

int64_t ErrorMap::pick(double u) const {
  const int64_t n = cells();
  if (n == 0) return -1;
  if (m_cdf.empty()) return std::min(n - 1, int64_t(u * double(n)));
  const double target = u * m_cdf.back();
  const auto it = std::upper_bound(m_cdf.begin(), m_cdf.end(), target);
  return std::min(n - 1, int64_t(it - m_cdf.begin()));
}

void ErrorMap::pixels(int64_t cell, int w, int h, int* x0, int* x1, int* y0, int* y1) const {
  const int cx = int(cell % m_res), cy = int((cell / m_res) % m_res);
  // Pixels whose cell_of is this cell: x with floor(x res / w) = cx.
  *x0 = int((int64_t(cx) * w + m_res - 1) / m_res);
  *x1 = std::max(*x0 + 1, int((int64_t(cx + 1) * w + m_res - 1) / m_res));
  *y0 = int((int64_t(cy) * h + m_res - 1) / m_res);
  *y1 = std::max(*y0 + 1, int((int64_t(cy + 1) * h + m_res - 1) / m_res));
  *x1 = std::min(*x1, w);
  *y1 = std::min(*y1, h);
  *x0 = std::min(*x0, *x1 - 1);
  *y0 = std::min(*y0, *y1 - 1);
}

}  // namespace pleno
