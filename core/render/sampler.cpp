#include "core/render/sampler.h"

#include <algorithm>
#include <cassert>
#include <cmath>

#include "core/util/random.h"
#include "core/util/thread_pool.h"

namespace pleno {

namespace {

// Per-thread output of a sampler, merged in thread order (deterministic for a fixed partition).
struct LocalSamples {
  std::vector<int64_t> counts;  // per ray of this thread's range
  std::vector<float> t0, t1, t;
  void push(float a, float b, float m) {
    t0.push_back(a);
    t1.push_back(b);
    t.push_back(m);
  }
};

// Runs fn(ray, local) for every ray on the pool; fn appends the ray's samples to local and
// returns their count. Merges into one SampleBuffer.
template <class Fn>
SampleBuffer build_parallel(int64_t n_rays, int64_t grain, Fn&& fn) {
  ThreadPool& pool = ThreadPool::global();
  std::vector<LocalSamples> locals(size_t(pool.size()));
  std::vector<int64_t> first_ray(size_t(pool.size()), -1);
  pool.parallel_for(
      n_rays,
      [&](int64_t b, int64_t e, int thread) {
        LocalSamples& l = locals[size_t(thread)];
        first_ray[size_t(thread)] = b;
        l.counts.reserve(size_t(e - b));
        for (int64_t r = b; r < e; ++r) l.counts.push_back(fn(r, l));
      },
      grain);
  SampleBuffer out;
  out.offsets.assign(size_t(n_rays) + 1, 0);
  size_t total = 0;
  for (auto& l : locals) total += l.t0.size();
  out.t0.reserve(total);
  out.t1.reserve(total);
  out.t.reserve(total);
  // Threads own contiguous ray ranges in thread order.
  for (size_t k = 0; k < locals.size(); ++k) {
    if (first_ray[k] < 0) continue;
    const LocalSamples& l = locals[k];
    for (size_t i = 0; i < l.counts.size(); ++i) out.offsets[size_t(first_ray[k]) + i + 1] = l.counts[i];
    out.t0.insert(out.t0.end(), l.t0.begin(), l.t0.end());
    out.t1.insert(out.t1.end(), l.t1.begin(), l.t1.end());
    out.t.insert(out.t.end(), l.t.begin(), l.t.end());
  }
  for (int64_t r = 0; r < n_rays; ++r) out.offsets[size_t(r) + 1] += out.offsets[size_t(r)];
  assert(size_t(out.offsets.back()) == out.t0.size());
  return out;
}

}  // namespace

float hash_uniform(uint64_t seed, uint64_t a, uint64_t b) {
  const uint64_t h = splitmix64(splitmix64(seed ^ splitmix64(a)) + b);
  return float(h >> 40) * (1.0f / 16777216.0f);  // 24 bits: exactly representable, < 1
}

SampleBuffer sample_stratified(const std::vector<RayInterval>& intervals, const StratifiedOptions& opt) {
  const int n = std::max(1, opt.n_samples);
  SampleBuffer out;
  const int64_t n_rays = int64_t(intervals.size());
  out.offsets.resize(size_t(n_rays) + 1);
  out.offsets[0] = 0;
  for (int64_t r = 0; r < n_rays; ++r) {
    const RayInterval& iv = intervals[size_t(r)];
    const bool ok = !iv.empty() && std::isfinite(iv.t_far);
    out.offsets[size_t(r) + 1] = out.offsets[size_t(r)] + (ok ? n : 0);
  }
  const size_t total = size_t(out.offsets.back());
  out.t0.resize(total);
  out.t1.resize(total);
  out.t.resize(total);
  ThreadPool::global().parallel_for(
      n_rays,
      [&](int64_t b, int64_t e, int) {
        for (int64_t r = b; r < e; ++r) {
          const int64_t o = out.offsets[size_t(r)];
          if (out.offsets[size_t(r) + 1] == o) continue;
          const double tn = intervals[size_t(r)].t_near, tf = intervals[size_t(r)].t_far;
          const double dt = (tf - tn) / n;
          // Boundaries from the index (not by accumulation), the last one exactly t_far.
          float prev = float(tn);
          for (int k = 0; k < n; ++k) {
            const float next = k + 1 == n ? float(tf) : float(tn + (k + 1) * dt);
            const size_t i = size_t(o + k);
            out.t0[i] = prev;
            out.t1[i] = next;
            const float u = opt.jitter ? hash_uniform(opt.seed, uint64_t(r), uint64_t(k)) : 0.5f;
            out.t[i] = prev + u * (next - prev);
            prev = next;
          }
        }
      },
      64);
  return out;
}

SampleBuffer sample_importance(const PackedSamples& coarse, const float* w, const ImportanceOptions& opt) {
  const int n_fine = std::max(0, opt.n_samples);
  const double mix = std::clamp(double(opt.uniform_mix), 0.0, 1.0);
  return build_parallel(coarse.n_rays, 16, [&](int64_t r, LocalSamples& out) -> int64_t {
    const int64_t b = coarse.offsets[r], e = coarse.offsets[r + 1];
    const size_t start = out.t0.size();
    double w_sum = 0, len_sum = 0;
    for (int64_t i = b; i < e; ++i) {
      const double len = double(coarse.t1[i]) - double(coarse.t0[i]);
      if (!std::isfinite(len) || !(len > 0)) continue;
      w_sum += std::max(0.0f, w[i]);
      len_sum += len;
    }
    // pdf mass of segment i.
    auto mass = [&](int64_t i) -> double {
      const double len = double(coarse.t1[i]) - double(coarse.t0[i]);
      if (!std::isfinite(len) || !(len > 0) || len_sum <= 0) return 0.0;
      const double u = len / len_sum;
      if (!(w_sum > 0)) return u;
      return (1.0 - mix) * std::max(0.0f, w[i]) / w_sum + mix * u;
    };
    double cdf = 0;  // CDF at the start of segment i
    int j = 0;       // next fine index to place
    const bool can_sample = len_sum > 0 && n_fine > 0;
    for (int64_t i = b; i < e; ++i) {
      const float a = coarse.t0[i], z = coarse.t1[i];
      const double m = can_sample ? mass(i) : 0.0;
      const double cdf_next = (i + 1 == e) ? 1.0 : cdf + m;  // the last segment absorbs rounding
      float prev = a;
      if (m > 0.0) {
        for (; j < n_fine; ++j) {
          const double uj =
              (j + (opt.jitter ? double(hash_uniform(opt.seed, uint64_t(r), uint64_t(j))) : 0.5)) / n_fine;
          if (uj >= cdf_next && i + 1 < e) break;
          const double frac = std::clamp((uj - cdf) / m, 0.0, 1.0);
          const float p = float(double(a) + frac * (double(z) - double(a)));
          if (p > prev && p < z) {  // duplicates would be zero-length segments: skip them
            out.push(prev, p, 0.5f * (prev + p));
            prev = p;
          }
        }
      }
      const float mid = std::isinf(z) ? coarse.t0[i] : 0.5f * (prev + z);
      out.push(prev, z, mid);
      cdf = cdf_next;
    }
    return int64_t(out.t0.size() - start);
  });
}

SampleBuffer pack_marches(int64_t n_rays, int max_samples, const MarchOneFn& march_one) {
  const int cap = std::max(0, max_samples);
  return build_parallel(n_rays, 64, [&](int64_t r, LocalSamples& out) -> int64_t {
    thread_local std::vector<float> scratch;
    scratch.resize(size_t(cap) * 2);
    const int c = cap > 0 ? march_one(r, scratch.data()) : 0;
    for (int k = 0; k < c; ++k) {
      const float a = scratch[2 * size_t(k)], z = scratch[2 * size_t(k) + 1];
      out.push(a, z, 0.5f * (a + z));
    }
    return c;
  });
}

}  // namespace pleno
