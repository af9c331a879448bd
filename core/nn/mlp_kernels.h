#pragma once
// Register-blocked matrix kernels of the fused MLP, written once over a SIMD wrapper S
// (core/nn/mlp_simd.h). All matrices are row-major float with explicit leading dimensions; the
// vector lanes always run along a matrix row (the feature axis of point-major activations), so
// point-major [points, features] tiles are used as they are, without transposes.
//
//   gemm:     C[p, c] = epi(sum_k A[p, k] * B[k, c])   p < n_rows, c < n_cols
//             A is broadcast one scalar at a time; B rows are loaded as vectors.
//   gemm_atb: D[r, c] += sum_p A[p, r] * X[p, c]      r < n_r, c < n_cols, p < n_rows
//             (the weight-gradient product dW += dZ^T In, accumulated in registers over p).
//
// n_rows of gemm must be a multiple of every point block below (kTileRows is); columns and
// gemm_atb rows may be anything (masked last vector, templated remainder rows). Internal to the
// MLP implementation.
#include <algorithm>
#include <cstdint>

#include "core/nn/mlp_simd.h"

namespace pleno::mlp_kernels {

// Points per tile: divisible by every point block (3, 4, 6, 8, 12, 16).
constexpr int kTileRows = 96;

enum class Epilogue {
  kNone,      // C = acc
  kRelu,      // C = max(acc, 0)
  kReluGrad,  // C = acc where H > 0 else 0 (backward through a ReLU whose output is H)
};

// Register blocking per wrapper: at most kMaxVectors column vectors per block, and how many
// points (gemm) / weight rows (gemm_atb) go with nv vectors. Chosen so accumulators + operands
// fit the register file (32 zmm for AVX-512, 16 ymm for AVX2, 16 xmm for the fallback).
template <class S>
struct Blocking;
#if defined(__AVX512F__)
template <>
struct Blocking<mlp_simd::SimdAvx512> {
  static constexpr int kMaxVectors = 4;
  static constexpr int points(int nv) { return nv == 4 ? 6 : nv == 3 ? 8 : nv == 2 ? 12 : 16; }
  static constexpr int rows(int nv) { return nv == 4 ? 6 : nv == 3 ? 8 : nv == 2 ? 12 : 16; }
};
#endif
#if defined(__AVX2__) && defined(__FMA__)
template <>
struct Blocking<mlp_simd::SimdAvx2> {
  static constexpr int kMaxVectors = 2;
  static constexpr int points(int nv) { return nv == 2 ? 6 : 8; }
  static constexpr int rows(int nv) { return nv == 2 ? 6 : 8; }
};
#endif
template <>
struct Blocking<mlp_simd::SimdScalar> {
  static constexpr int kMaxVectors = 1;
  static constexpr int points(int) { return 4; }
  static constexpr int rows(int) { return 4; }
};

template <class S, int P, int NV, Epilogue E>
inline void gemm_block(const float* __restrict A, int lda, const float* __restrict B, int ldb, int K,
                       float* __restrict C, int ldc, typename S::M last, const float* __restrict H, int ldh) {
  using V = typename S::V;
  constexpr int L = S::kLanes;
  V acc[P][NV];
#pragma GCC unroll 16
  for (int p = 0; p < P; ++p)
#pragma GCC unroll 4
    for (int v = 0; v < NV; ++v) acc[p][v] = S::zero();
  for (int k = 0; k < K; ++k) {
    V b[NV];
#pragma GCC unroll 4
    for (int v = 0; v < NV; ++v)
      b[v] = (v == NV - 1) ? S::load(B + size_t(k) * ldb + v * L, last) : S::load(B + size_t(k) * ldb + v * L);
#pragma GCC unroll 16
    for (int p = 0; p < P; ++p) {
      const V a = S::bcast(A + size_t(p) * lda + k);
#pragma GCC unroll 4
      for (int v = 0; v < NV; ++v) acc[p][v] = S::fma(a, b[v], acc[p][v]);
    }
  }
#pragma GCC unroll 16
  for (int p = 0; p < P; ++p) {
#pragma GCC unroll 4
    for (int v = 0; v < NV; ++v) {
      V r = acc[p][v];
      if constexpr (E == Epilogue::kRelu) r = S::max(r, S::zero());
      if constexpr (E == Epilogue::kReluGrad) {
        const float* h = H + size_t(p) * ldh + v * L;
        r = S::select_positive(r, v == NV - 1 ? S::load(h, last) : S::load(h));
      }
      float* c = C + size_t(p) * ldc + v * L;
      if (v == NV - 1)
        S::store(c, r, last);
      else
        S::store(c, r);
    }
  }
}

template <class S, int NV, Epilogue E>
inline void gemm_cols(int n_rows, const float* A, int lda, const float* B, int ldb, int K, float* C, int ldc,
                      typename S::M last, const float* H, int ldh) {
  constexpr int P = Blocking<S>::points(NV);
  for (int p = 0; p < n_rows; p += P)
    gemm_block<S, P, NV, E>(A + size_t(p) * lda, lda, B, ldb, K, C + size_t(p) * ldc, ldc, last,
                            E == Epilogue::kReluGrad ? H + size_t(p) * ldh : nullptr, ldh);
}

// C[n_rows, n_cols] (ldc) = epi(A[n_rows, K] (lda) * B[K, n_cols] (ldb)); H [n_rows, n_cols] (ldh)
// only for kReluGrad. n_rows % kTileRows == 0 or a multiple of every point block.
template <class S, Epilogue E>
void gemm(int n_rows, const float* A, int lda, const float* B, int ldb, int K, int n_cols, float* C, int ldc,
          const float* H = nullptr, int ldh = 0) {
  constexpr int L = S::kLanes;
  constexpr int kMaxV = Blocking<S>::kMaxVectors;
  for (int c0 = 0; c0 < n_cols; c0 += kMaxV * L) {
    const int rem = n_cols - c0;
    const int nv = std::min(kMaxV, (rem + L - 1) / L);
    const typename S::M last = S::mask_first(rem - (nv - 1) * L);
    const float* h = E == Epilogue::kReluGrad ? H + c0 : nullptr;
    switch (nv) {
      case 1: gemm_cols<S, 1, E>(n_rows, A, lda, B + c0, ldb, K, C + c0, ldc, last, h, ldh); break;
      case 2:
        if constexpr (kMaxV >= 2) gemm_cols<S, 2, E>(n_rows, A, lda, B + c0, ldb, K, C + c0, ldc, last, h, ldh);
        break;
      case 3:
        if constexpr (kMaxV >= 3) gemm_cols<S, 3, E>(n_rows, A, lda, B + c0, ldb, K, C + c0, ldc, last, h, ldh);
        break;
      case 4:
        if constexpr (kMaxV >= 4) gemm_cols<S, 4, E>(n_rows, A, lda, B + c0, ldb, K, C + c0, ldc, last, h, ldh);
        break;
    }
  }
}

template <class S, int R, int NV>
inline void gemm_atb_block(int n_rows, const float* __restrict A, int lda, const float* __restrict X, int ldx,
                           float* __restrict D, int ldd, typename S::M last) {
  using V = typename S::V;
  constexpr int L = S::kLanes;
  V acc[R][NV];
#pragma GCC unroll 16
  for (int r = 0; r < R; ++r)
#pragma GCC unroll 4
    for (int v = 0; v < NV; ++v)
      acc[r][v] = v == NV - 1 ? S::load(D + size_t(r) * ldd + v * L, last) : S::load(D + size_t(r) * ldd + v * L);
  for (int p = 0; p < n_rows; ++p) {
    V x[NV];
#pragma GCC unroll 4
    for (int v = 0; v < NV; ++v)
      x[v] = v == NV - 1 ? S::load(X + size_t(p) * ldx + v * L, last) : S::load(X + size_t(p) * ldx + v * L);
#pragma GCC unroll 16
    for (int r = 0; r < R; ++r) {
      const V a = S::bcast(A + size_t(p) * lda + r);
#pragma GCC unroll 4
      for (int v = 0; v < NV; ++v) acc[r][v] = S::fma(a, x[v], acc[r][v]);
    }
  }
#pragma GCC unroll 16
  for (int r = 0; r < R; ++r)
#pragma GCC unroll 4
    for (int v = 0; v < NV; ++v) {
      float* d = D + size_t(r) * ldd + v * L;
      if (v == NV - 1)
        S::store(d, acc[r][v], last);
      else
        S::store(d, acc[r][v]);
    }
}

// Remainder rows: dispatches a runtime row count r in [1, RMax] to its template.
template <class S, int NV, int R>
inline void gemm_atb_rows(int r, int n_rows, const float* A, int lda, const float* X, int ldx, float* D, int ldd,
                          typename S::M last) {
  if constexpr (R >= 1) {
    if (r == R)
      gemm_atb_block<S, R, NV>(n_rows, A, lda, X, ldx, D, ldd, last);
    else
      gemm_atb_rows<S, NV, R - 1>(r, n_rows, A, lda, X, ldx, D, ldd, last);
  }
}

template <class S, int NV>
inline void gemm_atb_cols(int n_rows, const float* A, int lda, int n_r, const float* X, int ldx, float* D, int ldd,
                          typename S::M last) {
  constexpr int R = Blocking<S>::rows(NV);
  int r0 = 0;
  for (; r0 + R <= n_r; r0 += R) gemm_atb_block<S, R, NV>(n_rows, A + r0, lda, X, ldx, D + size_t(r0) * ldd, ldd, last);
  if (r0 < n_r) gemm_atb_rows<S, NV, R - 1>(n_r - r0, n_rows, A + r0, lda, X, ldx, D + size_t(r0) * ldd, ldd, last);
}

// D[n_r, n_cols] (ldd) += A[n_rows, n_r]^T (lda) * X[n_rows, n_cols] (ldx).
template <class S>
void gemm_atb(int n_rows, const float* A, int lda, int n_r, const float* X, int ldx, int n_cols, float* D, int ldd) {
  constexpr int L = S::kLanes;
  constexpr int kMaxV = Blocking<S>::kMaxVectors;
  for (int c0 = 0; c0 < n_cols; c0 += kMaxV * L) {
    const int rem = n_cols - c0;
    const int nv = std::min(kMaxV, (rem + L - 1) / L);
    const typename S::M last = S::mask_first(rem - (nv - 1) * L);
    switch (nv) {
      case 1: gemm_atb_cols<S, 1>(n_rows, A, lda, n_r, X + c0, ldx, D + c0, ldd, last); break;
      case 2:
        if constexpr (kMaxV >= 2) gemm_atb_cols<S, 2>(n_rows, A, lda, n_r, X + c0, ldx, D + c0, ldd, last);
        break;
      case 3:
        if constexpr (kMaxV >= 3) gemm_atb_cols<S, 3>(n_rows, A, lda, n_r, X + c0, ldx, D + c0, ldd, last);
        break;
      case 4:
        if constexpr (kMaxV >= 4) gemm_atb_cols<S, 4>(n_rows, A, lda, n_r, X + c0, ldx, D + c0, ldd, last);
        break;
    }
  }
}

// Flat elementwise maps over n floats with a masked tail.
template <class S, class F>
inline void map1(int64_t n, const float* a, float* out, F f) {
  constexpr int L = S::kLanes;
  int64_t i = 0;
  for (; i + L <= n; i += L) S::store(out + i, f(S::load(a + i)));
  if (i < n) {
    const typename S::M m = S::mask_first(int(n - i));
    S::store(out + i, f(S::load(a + i, m)), m);
  }
}
template <class S, class F>
inline void map2(int64_t n, const float* a, const float* b, float* out, F f) {
  constexpr int L = S::kLanes;
  int64_t i = 0;
  for (; i + L <= n; i += L) S::store(out + i, f(S::load(a + i), S::load(b + i)));
  if (i < n) {
    const typename S::M m = S::mask_first(int(n - i));
    S::store(out + i, f(S::load(a + i, m), S::load(b + i, m)), m);
  }
}

}  // namespace pleno::mlp_kernels
