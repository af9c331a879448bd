#include "core/render/volume_renderer.h"

#include <algorithm>
#include <cassert>

#include "core/util/thread_pool.h"

namespace pleno {

namespace {

constexpr double kFloatMax = double(std::numeric_limits<float>::max());
constexpr int64_t kRayGrain = 64;

// One segment's optical depth with every 0 * inf case defined (see the header).
struct Segment {
  double tau = 0;          // optical depth, >= 0, may be +inf
  double delta = 0;        // t1 - t0, may be +inf
  double mid = 0;          // depth position m_i
  bool sigma_grad = true;  // d sigma_clamped / d sigma = 1 (sigma inside [0, FLT_MAX])
};

inline Segment segment(float sigma, float t0, float t1) {
  Segment s;
  double sg;
  if (sigma >= 0.0f && double(sigma) <= kFloatMax) {
    sg = sigma;
  } else {
    s.sigma_grad = false;
    sg = sigma > 0.0f ? kFloatMax : 0.0;  // +inf -> FLT_MAX; NaN and negatives -> 0
  }
  s.delta = double(t1) - double(t0);
  s.tau = (sg > 0.0 && s.delta > 0.0) ? sg * s.delta : 0.0;
  s.mid = std::isinf(t1) ? double(t0) : 0.5 * (double(t0) + double(t1));
  return s;
}

inline bool stop_here(double T, double t_stop) {
  return T < t_stop || T == 0.0;
}

// Continues a ray's totals over samples [b, e) (the forward function, also pass 1 of the
// backward); returns the first sample not composited.
// tape_T / tape_w (or null): each composited sample's T_i and w_i.
inline int64_t continue_totals(RayCompositeState& r, int64_t b, int64_t e, const float* t0, const float* t1,
                               const float* sigma, const float* rgb, double t_stop, float* weights,
                               double* tape_T = nullptr, double* tape_w = nullptr) {
  int64_t i = b;
  for (; i < e && !r.stopped; ++i) {
    const double T = std::exp(-r.S);
    if (stop_here(T, t_stop)) {
      r.stopped = true;
      break;
    }
    const Segment s = segment(sigma[i], t0[i], t1[i]);
    const double w = T * -std::expm1(-s.tau);
    if (tape_T) {
      tape_T[i] = T;
      tape_w[i] = w;
    }
    if (w > 0.0) {
      // w > 0 guard: a zero-weight sample's colour (possibly garbage) never enters the sum.
      const float* c = rgb + 3 * i;
      r.rgb[0] += w * c[0];
      r.rgb[1] += w * c[1];
      r.rgb[2] += w * c[2];
      r.depth += w * s.mid;
    }
    if (weights) weights[i] = float(w);
    r.S += s.tau;
  }
  if (!r.stopped && stop_here(std::exp(-r.S), t_stop)) r.stopped = true;
  const int64_t stop = i;
  if (weights)
    for (; i < e; ++i) weights[i] = 0.0f;
  return stop;
}

// Totals of one ray's samples [b, e).
struct RayTotals : RayCompositeState {
  int64_t stop = 0;  // first sample not composited
};

inline RayTotals ray_totals(int64_t b, int64_t e, const float* t0, const float* t1, const float* sigma,
                            const float* rgb, double t_stop, float* weights, CompositeTape* tape = nullptr) {
  RayTotals r;
  r.stop = continue_totals(r, b, e, t0, t1, sigma, rgb, t_stop, weights, tape ? tape->T.data() : nullptr,
                           tape ? tape->w.data() : nullptr);
  return r;
}

inline const float* background_of(const CompositeOptions& o, int64_t ray) {
  return o.background_per_ray ? o.background_per_ray + 3 * ray : o.background.data();
}

}  // namespace

void SampleBuffer::truncate(int64_t n) {
  if (n >= n_rays()) return;
  offsets.resize(size_t(std::max<int64_t>(n, 0)) + 1);
  resize_samples();
}

std::vector<float> SampleBuffer::positions(const float* origins, const float* directions) const {
  std::vector<float> p(size_t(n_samples()) * 3);
  ThreadPool::global().parallel_for(
      n_rays(),
      [&](int64_t rb, int64_t re, int) {
        for (int64_t r = rb; r < re; ++r) {
          const float* o = origins + 3 * r;
          const float* d = directions + 3 * r;
          for (int64_t i = offsets[size_t(r)]; i < offsets[size_t(r) + 1]; ++i)
            for (int c = 0; c < 3; ++c) p[size_t(i) * 3 + c] = o[c] + t[size_t(i)] * d[c];
        }
      },
      kRayGrain);
  return p;
}

std::vector<int64_t> offsets_from_ray_indices(const int32_t* ray_index, int64_t n_samples, int64_t n_rays) {
  std::vector<int64_t> off(size_t(n_rays) + 1, 0);
  for (int64_t i = 0; i < n_samples; ++i) {
    assert(ray_index[i] >= 0 && ray_index[i] < n_rays && (i == 0 || ray_index[i] >= ray_index[i - 1]));
    ++off[size_t(ray_index[i]) + 1];
  }
  for (int64_t r = 0; r < n_rays; ++r) off[size_t(r) + 1] += off[size_t(r)];
  return off;
}

void composite_forward(const PackedSamples& samples, const float* sigma, const float* rgb,
                       const CompositeOptions& options, const CompositeOutputs& out) {
  const double t_stop = std::max(0.0f, options.t_stop);
  CompositeTape* tape = out.tape;
  if (tape) {
    tape->totals.resize(size_t(samples.n_rays));
    tape->stop.resize(size_t(samples.n_rays));
    tape->T.resize(size_t(samples.n_samples()));
    tape->w.resize(size_t(samples.n_samples()));
  }
  ThreadPool::global().parallel_for(
      samples.n_rays,
      [&](int64_t rb, int64_t re, int) {
        for (int64_t r = rb; r < re; ++r) {
          const int64_t b = samples.offsets[r], e = samples.offsets[r + 1];
          const RayTotals t = ray_totals(b, e, samples.t0, samples.t1, sigma, rgb, t_stop, out.weights, tape);
          if (tape) {
            tape->totals[size_t(r)] = t;
            tape->stop[size_t(r)] = t.stop;
          }
          composite_finish(t, background_of(options, r), out.rgb + 3 * r, out.opacity ? out.opacity + r : nullptr,
                           out.depth ? out.depth + r : nullptr);
          if (out.n_composited) out.n_composited[r] = int32_t(t.stop - b);
        }
      },
      kRayGrain);
}

int64_t composite_count_continue(double* S, bool* stopped, int64_t b, int64_t e, const float* t0, const float* t1,
                                 const float* sigma, float t_stop_in) {
  // continue_totals' loop without colours: the same stop rule on the same running sum.
  const double t_stop = std::max(0.0f, t_stop_in);
  int64_t i = b;
  for (; i < e && !stop_here(std::exp(-*S), t_stop); ++i) *S += segment(sigma[i], t0[i], t1[i]).tau;
  *stopped = stop_here(std::exp(-*S), t_stop);
  return i - b;
}

int64_t composite_continue(RayCompositeState& s, int64_t b, int64_t e, const float* t0, const float* t1,
                           const float* sigma, const float* rgb, float t_stop) {
  return continue_totals(s, b, e, t0, t1, sigma, rgb, std::max(0.0f, t_stop), nullptr) - b;
}

void composite_finish(const RayCompositeState& s, const float* bg, float* rgb, float* opacity, float* depth) {
  const double o = -std::expm1(-s.S);
  const double bg_w = std::max(0.0, 1.0 - o);
  for (int c = 0; c < 3; ++c) rgb[c] = float(s.rgb[c] + bg_w * bg[c]);
  if (opacity) *opacity = float(o);
  if (depth) *depth = float(o) == 0.0f ? kNoDepth : float(s.depth);
}

void composite_backward(const PackedSamples& samples, const float* sigma, const float* rgb,
                        const CompositeOptions& options, const float* d_ray_rgb, const float* d_ray_opacity,
                        const float* d_ray_depth, float* d_sigma, float* d_rgb, const CompositeTape* tape) {
  const double t_stop = std::max(0.0f, options.t_stop);
  const float* t0 = samples.t0;
  const float* t1 = samples.t1;
  ThreadPool::global().parallel_for(
      samples.n_rays,
      [&](int64_t rb, int64_t re, int) {
        for (int64_t r = rb; r < re; ++r) {
          const int64_t b = samples.offsets[r], e = samples.offsets[r + 1];
          // Pass 1: totals and the termination point, exactly as the forward (or the forward's).
          RayTotals tot;
          if (tape) {
            static_cast<RayCompositeState&>(tot) = tape->totals[size_t(r)];
            tot.stop = tape->stop[size_t(r)];
          } else {
            tot = ray_totals(b, e, t0, t1, sigma, rgb, t_stop, nullptr);
          }
          const double opacity = -std::expm1(-tot.S);
          const double T_end = std::exp(-tot.S);
          const float* bg = background_of(options, r);
          const double g[3] = {d_ray_rgb[3 * r], d_ray_rgb[3 * r + 1], d_ray_rgb[3 * r + 2]};
          const double g_o = d_ray_opacity ? d_ray_opacity[r] : 0.0;
          // The depth sentinel is a constant: no gradient flows through it.
          const double g_d = (d_ray_depth && float(opacity) != 0.0f) ? d_ray_depth[r] : 0.0;
          // Terms of dL/dtau_i that do not depend on i.
          const double common = -T_end * (g[0] * bg[0] + g[1] * bg[1] + g[2] * bg[2]) + g_o * T_end;

          // Pass 2: suffix sums sum_{k>i} as total - prefix, in double.
          double S = 0, pc[3] = {0, 0, 0}, pd = 0;
          double T = 1.0;  // exp(-S), carried over from the previous sample's T_next (same value)
          for (int64_t i = b; i < tot.stop; ++i) {
            const Segment s = segment(sigma[i], t0[i], t1[i]);
            if (tape) T = tape->T[size_t(i)];
            const double w = tape ? tape->w[size_t(i)] : T * -std::expm1(-s.tau);
            const float* c = rgb + 3 * i;
            if (w > 0.0) {
              pc[0] += w * c[0];
              pc[1] += w * c[1];
              pc[2] += w * c[2];
              pd += w * s.mid;
            }
            const bool last = i + 1 == tot.stop;  // the suffix is exactly empty: no rounding residue
            double T_next;
            if (tape) {
              T_next = last ? T_end : tape->T[size_t(i) + 1];
            } else {
              S += s.tau;
              T_next = std::exp(-S);
            }
            double d_tau = common;
            for (int ch = 0; ch < 3; ++ch) {
              const double suffix = last ? 0.0 : tot.rgb[ch] - pc[ch];
              const double tc = T_next > 0.0 ? T_next * c[ch] : 0.0;
              d_tau += g[ch] * (tc - suffix);
            }
            if (g_d != 0.0) d_tau += g_d * ((T_next > 0.0 ? T_next * s.mid : 0.0) - (last ? 0.0 : tot.depth - pd));
            const bool pass = s.sigma_grad && std::isfinite(s.delta) && s.delta > 0.0;
            d_sigma[i] = pass ? float(d_tau * s.delta) : 0.0f;
            for (int ch = 0; ch < 3; ++ch) d_rgb[3 * i + ch] = float(w * g[ch]);
            T = T_next;
          }
          for (int64_t i = tot.stop; i < e; ++i) {
            d_sigma[i] = 0.0f;
            d_rgb[3 * i] = d_rgb[3 * i + 1] = d_rgb[3 * i + 2] = 0.0f;
          }
        }
      },
      kRayGrain);
}

CompositeResult composite(const PackedSamples& samples, const float* sigma, const float* rgb,
                          const CompositeOptions& options, bool want_weights) {
  CompositeResult res;
  res.rgb.resize(size_t(samples.n_rays) * 3);
  res.opacity.resize(size_t(samples.n_rays));
  res.depth.resize(size_t(samples.n_rays));
  res.n_composited.resize(size_t(samples.n_rays));
  if (want_weights) res.weights.resize(size_t(samples.n_samples()));
  composite_forward(samples, sigma, rgb, options,
                    CompositeOutputs{res.rgb.data(), res.opacity.data(), res.depth.data(),
                                     want_weights ? res.weights.data() : nullptr, res.n_composited.data()});
  return res;
}

}  // namespace pleno
