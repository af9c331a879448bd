#pragma once
// Thin SIMD wrappers the fused MLP kernels (core/nn/mlp_kernels.h) are written against. Each
// wrapper is a struct of static functions over one vector type V (kLanes floats) and a lane mask
// M selecting the first k lanes (for column tails). Which wrappers exist is decided at compile
// time by the target flags (-march=native by default): SimdAvx512 needs __AVX512F__, SimdAvx2
// needs __AVX2__ + __FMA__, SimdScalar always exists (plain loops the compiler may vectorise).
// Internal to the MLP implementation; not part of the public core API.
#include <algorithm>
#include <cmath>
#include <cstdint>

#if defined(__AVX512F__) || defined(__AVX2__)
#include <immintrin.h>
#endif

namespace pleno::mlp_simd {

// exp(x) for x already clamped to [-87, 88]: x = n ln2 + r, |r| <= ln2/2, exp(r) by its Taylor
// polynomial to degree 7 (truncation error < 6e-9 relative), times 2^n. Written once over a
// generic vector type so every wrapper shares the same arithmetic.
template <class S>
inline typename S::V exp_clamped_poly(typename S::V x, typename S::V& n_out) {
  using V = typename S::V;
  const V n = S::round(S::mul(x, S::set1(1.44269504088896341f)));
  // Two-part ln2 so r = x - n ln2 keeps its low bits (ln2_hi has few mantissa bits).
  V r = S::fma(n, S::set1(-0.693359375f), x);
  r = S::fma(n, S::set1(2.12194440e-4f), r);
  V p = S::set1(1.0f / 5040.0f);
  p = S::fma(p, r, S::set1(1.0f / 720.0f));
  p = S::fma(p, r, S::set1(1.0f / 120.0f));
  p = S::fma(p, r, S::set1(1.0f / 24.0f));
  p = S::fma(p, r, S::set1(1.0f / 6.0f));
  p = S::fma(p, r, S::set1(0.5f));
  p = S::fma(p, r, S::set1(1.0f));
  p = S::fma(p, r, S::set1(1.0f));
  n_out = n;
  return p;
}

#if defined(__AVX512F__)
struct SimdAvx512 {
  static constexpr int kLanes = 16;
  static constexpr const char* kName = "avx512";
  using V = __m512;
  using M = __mmask16;
  static M mask_first(int k) { return k >= 16 ? M(0xFFFF) : M((1u << k) - 1u); }
  static V zero() { return _mm512_setzero_ps(); }
  static V set1(float a) { return _mm512_set1_ps(a); }
  static V load(const float* p) { return _mm512_loadu_ps(p); }
  static V load(const float* p, M m) { return _mm512_maskz_loadu_ps(m, p); }
  static void store(float* p, V v) { _mm512_storeu_ps(p, v); }
  static void store(float* p, V v, M m) { _mm512_mask_storeu_ps(p, m, v); }
  static V bcast(const float* p) { return _mm512_set1_ps(*p); }
  static V fma(V a, V b, V c) { return _mm512_fmadd_ps(a, b, c); }
  static V add(V a, V b) { return _mm512_add_ps(a, b); }
  static V sub(V a, V b) { return _mm512_sub_ps(a, b); }
  static V mul(V a, V b) { return _mm512_mul_ps(a, b); }
  static V div(V a, V b) { return _mm512_div_ps(a, b); }
  // maskz forms: the plain ones pass _mm512_undefined_ps(), which GCC 12 warns about when inlined.
  static V max(V a, V b) { return _mm512_maskz_max_ps(0xFFFF, a, b); }
  static V min(V a, V b) { return _mm512_maskz_min_ps(0xFFFF, a, b); }
  static V round(V a) { return _mm512_maskz_roundscale_ps(0xFFFF, a, _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC); }
  // a where h > 0, else 0 (ReLU derivative applied to a gradient).
  static V select_positive(V a, V h) {
    return _mm512_maskz_mov_ps(_mm512_cmp_ps_mask(h, _mm512_setzero_ps(), _CMP_GT_OQ), a);
  }
  static V exp(V x) {
    x = min(max(x, set1(-87.0f)), set1(88.0f));
    V n;
    V p = exp_clamped_poly<SimdAvx512>(x, n);
    return _mm512_maskz_scalef_ps(0xFFFF, p, n);
  }
};
#endif

#if defined(__AVX2__) && defined(__FMA__)
struct SimdAvx2 {
  static constexpr int kLanes = 8;
  static constexpr const char* kName = "avx2";
  using V = __m256;
  using M = __m256i;
  static M mask_first(int k) {
    const __m256i idx = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    return _mm256_cmpgt_epi32(_mm256_set1_epi32(k), idx);
  }
  static V zero() { return _mm256_setzero_ps(); }
  static V set1(float a) { return _mm256_set1_ps(a); }
  static V load(const float* p) { return _mm256_loadu_ps(p); }
  static V load(const float* p, M m) { return _mm256_maskload_ps(p, m); }
  static void store(float* p, V v) { _mm256_storeu_ps(p, v); }
  static void store(float* p, V v, M m) { _mm256_maskstore_ps(p, m, v); }
  static V bcast(const float* p) { return _mm256_broadcast_ss(p); }
  static V fma(V a, V b, V c) { return _mm256_fmadd_ps(a, b, c); }
  static V add(V a, V b) { return _mm256_add_ps(a, b); }
  static V sub(V a, V b) { return _mm256_sub_ps(a, b); }
  static V mul(V a, V b) { return _mm256_mul_ps(a, b); }
  static V div(V a, V b) { return _mm256_div_ps(a, b); }
  static V max(V a, V b) { return _mm256_max_ps(a, b); }
  static V min(V a, V b) { return _mm256_min_ps(a, b); }
  static V round(V a) { return _mm256_round_ps(a, _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC); }
  static V select_positive(V a, V h) { return _mm256_and_ps(a, _mm256_cmp_ps(h, _mm256_setzero_ps(), _CMP_GT_OQ)); }
  static V exp(V x) {
    x = min(max(x, set1(-87.0f)), set1(88.0f));
    V n;
    V p = exp_clamped_poly<SimdAvx2>(x, n);
    // 2^n by building the exponent bits; n in [-126, 127] after the clamp above.
    const __m256i e = _mm256_slli_epi32(_mm256_add_epi32(_mm256_cvtps_epi32(n), _mm256_set1_epi32(127)), 23);
    return _mm256_mul_ps(p, _mm256_castsi256_ps(e));
  }
};
#endif

// Portable fallback: 8 lanes as a plain array; the loops are simple enough for the compiler to
// vectorise with whatever the target offers (SSE on x86-64-v2).
struct SimdScalar {
  static constexpr int kLanes = 8;
  static constexpr const char* kName = "scalar";
  struct V {
    float v[8];
  };
  using M = int;  // number of active leading lanes
  static M mask_first(int k) { return std::min(k, 8); }
  static V zero() { return set1(0.0f); }
  static V set1(float a) {
    V r;
    for (int i = 0; i < 8; ++i) r.v[i] = a;
    return r;
  }
  static V load(const float* p) {
    V r;
    for (int i = 0; i < 8; ++i) r.v[i] = p[i];
    return r;
  }
  static V load(const float* p, M m) {
    V r;
    for (int i = 0; i < 8; ++i) r.v[i] = i < m ? p[i] : 0.0f;
    return r;
  }
  static void store(float* p, V v) {
    for (int i = 0; i < 8; ++i) p[i] = v.v[i];
  }
  static void store(float* p, V v, M m) {
    for (int i = 0; i < m; ++i) p[i] = v.v[i];
  }
  static V bcast(const float* p) { return set1(*p); }
#define PLENO_SCALAR_BINOP(name, expr) \
  static V name(V a, V b) {            \
    V r;                               \
    for (int i = 0; i < 8; ++i) {      \
      const float x = a.v[i], y = b.v[i]; \
      r.v[i] = (expr);                 \
    }                                  \
    return r;                          \
  }
  PLENO_SCALAR_BINOP(add, x + y)
  PLENO_SCALAR_BINOP(sub, x - y)
  PLENO_SCALAR_BINOP(mul, x * y)
  PLENO_SCALAR_BINOP(div, x / y)
  PLENO_SCALAR_BINOP(max, x > y ? x : y)
  PLENO_SCALAR_BINOP(min, x < y ? x : y)
  PLENO_SCALAR_BINOP(select_positive, y > 0.0f ? x : 0.0f)
#undef PLENO_SCALAR_BINOP
  static V fma(V a, V b, V c) {
    V r;
    for (int i = 0; i < 8; ++i) r.v[i] = a.v[i] * b.v[i] + c.v[i];  // std::fma is a libm call without FMA hardware
    return r;
  }
  static V round(V a) {
    V r;
    for (int i = 0; i < 8; ++i) r.v[i] = std::nearbyint(a.v[i]);
    return r;
  }
  static V exp(V x) {
    x = min(max(x, set1(-87.0f)), set1(88.0f));
    V n;
    V p = exp_clamped_poly<SimdScalar>(x, n);
    V r;
    for (int i = 0; i < 8; ++i) r.v[i] = std::ldexp(p.v[i], static_cast<int>(n.v[i]));
    return r;
  }
};

}  // namespace pleno::mlp_simd
