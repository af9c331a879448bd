#pragma once
// Sample positions for the encoding and field benchmarks.
#include <cmath>
#include <cstdint>
#include <random>
#include <vector>

namespace pleno::bench {

inline std::vector<float> uniform_points(int64_t n, int d, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  std::vector<float> x(size_t(n) * d);
  for (float& v : x) v = u(rng);
  return x;
}

// Points as a NeRF batch sees them: rays through the unit cube, `per_ray` samples each at
// instant-ngp's step sqrt(3)/1024, so consecutive points are neighbours (the locality a real
// training batch has). Positions wrap around the cube. dirs (if not null) gets each point's unit
// ray direction [n, 3].
inline std::vector<float> ray_points(int64_t n, uint64_t seed, int per_ray = 256, std::vector<float>* dirs = nullptr) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  std::normal_distribution<float> g(0.0f, 1.0f);
  std::vector<float> x(size_t(n) * 3);
  if (dirs) dirs->resize(size_t(n) * 3);
  for (int64_t r = 0; r < n / per_ray; ++r) {
    float o[3], d[3], len = 0;
    for (int j = 0; j < 3; ++j) o[j] = u(rng), d[j] = g(rng), len += d[j] * d[j];
    len = std::sqrt(len);
    for (int s = 0; s < per_ray; ++s)
      for (int j = 0; j < 3; ++j) {
        const float t = (s - per_ray / 2) * (std::sqrt(3.0f) / 1024);
        const float v = o[j] + t * d[j] / len;
        x[size_t(r * per_ray + s) * 3 + j] = v - std::floor(v);
        if (dirs) (*dirs)[size_t(r * per_ray + s) * 3 + j] = d[j] / len;
      }
  }
  return x;
}

}  // namespace pleno::bench
