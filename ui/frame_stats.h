#pragma once
// Rolling frame-time statistics (median and 99th percentile of the last N frames).
#include <algorithm>
#include <cstddef>
#include <vector>

namespace pleno::ui {

class FrameStats {
 public:
  explicit FrameStats(size_t capacity = 600) : m_capacity(capacity) { m_values.reserve(capacity); }

  void add(double seconds) {
    if (m_values.size() < m_capacity) m_values.push_back(seconds);
    else m_values[m_next] = seconds;
    m_next = (m_next + 1) % m_capacity;
    ++m_count;
  }
  size_t count() const { return m_count; }
  // q in [0, 1]; 0 when empty.
  double quantile(double q) const {
    if (m_values.empty()) return 0;
    std::vector<double> v = m_values;
    const size_t k = std::min(v.size() - 1, size_t(q * double(v.size() - 1) + 0.5));
    std::nth_element(v.begin(), v.begin() + k, v.end());
    return v[k];
  }
  double median() const { return quantile(0.5); }
  double p99() const { return quantile(0.99); }
  const std::vector<double>& values() const { return m_values; }

 private:
  size_t m_capacity;
  std::vector<double> m_values;
  size_t m_next = 0;
  size_t m_count = 0;
};

}  // namespace pleno::ui
