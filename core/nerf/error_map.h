#pragma once
// Pixel selection by error (torch-ngp's error map, TrainerOptions::error_map_resolution): each
// training view is cut into res x res cells, each holding a running mean of the squared error of
// the rays trained in it; a ray picks a cell with probability proportional to its error and a
// pixel uniformly inside the cell. Cells start equal (the first rays spread uniformly).
#include <cstddef>
#include <cstdint>
#include <vector>

namespace pleno {

class ErrorMap {
 public:
  ErrorMap() = default;
  ErrorMap(int n_views, int res, float initial = 1.0f);

  bool empty() const { return m_values.empty(); }
  int resolution() const { return m_res; }
  int64_t cells() const { return int64_t(m_values.size()); }
  float value(int64_t cell) const { return m_values[size_t(cell)]; }

  // The cell of pixel (x, y) of view `view` (width w, height h).
  int32_t cell_of(int view, int x, int y, int w, int h) const {
    return int32_t((int64_t(view) * m_res + int64_t(y) * m_res / h) * m_res + int64_t(x) * m_res / w);
  }
  // Running mean: value = keep * value + (1 - keep) * squared_error (non-finite errors ignored).
  void record(int32_t cell, float squared_error, float keep = 0.75f);
  // Rebuilds the sampling distribution from the current values (call before pick()s).
  void rebuild();
  // The cell whose share of the total error contains u * total (u in [0, 1)): cells are picked
  // with probability value / sum of values. A map whose values are all zero picks uniformly.
  int64_t pick(double u) const;
  int view_of(int64_t cell) const { return int(cell / (int64_t(m_res) * m_res)); }
  // Pixel range [x0, x1) x [y0, y1) of a cell of its view, w x h pixels (at least one pixel).
  void pixels(int64_t cell, int w, int h, int* x0, int* x1, int* y0, int* y1) const;

 private:
  int m_res = 0;
  std::vector<float> m_values;  // [views][res][res], x fastest
  std::vector<double> m_cdf;    // cumulative values, or empty when all are zero
};

}  // namespace pleno
