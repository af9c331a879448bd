#include "core/nn/mlp_bf16.h"

#include <algorithm>
#include <cstring>
#include <stdexcept>

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#define PLENO_MLP_BF16_KERNELS 1
#include <immintrin.h>
#endif

namespace pleno::mlp_bf16 {

uint16_t to_bf16(float f) {
  uint32_t b;
  std::memcpy(&b, &f, 4);
  if ((b & 0x7FFFFFFFu) > 0x7F800000u) return uint16_t((b >> 16) | 0x40u);  // NaN stays a (quiet) NaN
  b += 0x7FFFu + ((b >> 16) & 1u);
  return uint16_t(b >> 16);
}

float from_bf16(uint16_t h) {
  const uint32_t b = uint32_t(h) << 16;
  float f;
  std::memcpy(&f, &b, 4);
  return f;
}

bool available() {
#if defined(PLENO_MLP_BF16_KERNELS)
  static const bool ok = __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512bw") &&
                         __builtin_cpu_supports("avx512vl") && __builtin_cpu_supports("avx512bf16") &&
                         __builtin_cpu_supports("bmi2");
  return ok;
#else
  return false;
#endif
}

namespace {

uint32_t pair(float lo, float hi) { return uint32_t(to_bf16(lo)) | (uint32_t(to_bf16(hi)) << 16); }

int max_dim(const Shape& s, int first, int last) {
  int m = 0;
  for (int l = first; l <= last; ++l) m = std::max(m, s.dims[l]);
  return m;
}

}  // namespace

void pack_forward(const Shape& s, const float* params, PackedWeights& out) {
  out.offset.resize(size_t(s.n_layers));
  size_t total = 0;
  for (int l = 0; l < s.n_layers; ++l) {
    out.offset[l] = total;
    total += size_t(even(s.dims[l]) / 2) * even(s.dims[l + 1]);
  }
  out.pairs.assign(total, 0u);
  for (int l = 0; l < s.n_layers; ++l) {
    const int ni = s.dims[l], no = s.dims[l + 1], ld = even(no);
    const float* w = params + s.offsets[l];  // [no, ni]
    uint32_t* p = out.pairs.data() + out.offset[l];
    for (int k2 = 0; k2 < even(ni) / 2; ++k2)
      for (int c = 0; c < no; ++c) {
        const int i = 2 * k2;
        p[size_t(k2) * ld + c] = pair(w[size_t(c) * ni + i], i + 1 < ni ? w[size_t(c) * ni + i + 1] : 0.0f);
      }
  }
}

void pack_backward(const Shape& s, const float* params, PackedWeights& out) {
  out.offset.resize(size_t(s.n_layers));
  size_t total = 0;
  for (int l = 0; l < s.n_layers; ++l) {
    out.offset[l] = total;
    total += size_t(even(s.dims[l + 1]) / 2) * even(s.dims[l]);
  }
  out.pairs.assign(total, 0u);
  for (int l = 0; l < s.n_layers; ++l) {
    const int ni = s.dims[l], no = s.dims[l + 1], ld = even(ni);
    const float* w = params + s.offsets[l];  // [no, ni]
    uint32_t* p = out.pairs.data() + out.offset[l];
    for (int k2 = 0; k2 < even(no) / 2; ++k2)
      for (int c = 0; c < ni; ++c) {
        const int o = 2 * k2;
        p[size_t(k2) * ld + c] = pair(w[size_t(o) * ni + c], o + 1 < no ? w[size_t(o + 1) * ni + c] : 0.0f);
      }
  }
}

TileScratch::TileScratch(const Shape& s) {
  const int n_in = s.dims[0], n_out = s.dims[s.n_layers];
  const int width = s.n_layers > 1 ? max_dim(s, 1, s.n_layers - 1) : 0;
  xb.resize(size_t(kTileRows) * even(n_in));
  for (auto& h : hid) h.resize(size_t(kTileRows) * even(std::max(width, 1)));
  const int cur = even(std::max(width, n_out));
  for (auto& c : cur_pm) c.resize(size_t(kTileRows) * cur);
  cur_i.resize(size_t(kTileRows / 2) * cur);
  in_i.resize(size_t(kTileRows / 2) * even(std::max(width, n_in)));
}

#if !defined(PLENO_MLP_BF16_KERNELS)

void forward_tile(const Shape&, const PackedWeights&, const float*, uint32_t* const*, float*, TileScratch&) {
  throw std::logic_error("mlp_bf16: no bf16 kernels in this build");
}
void backward_tile(const Shape&, const PackedWeights&, const float*, const float*, const uint32_t* const*, float*,
                   float*, TileScratch&) {
  throw std::logic_error("mlp_bf16: no bf16 kernels in this build");
}

#else

// Everything below is compiled for AVX-512 + BF16 whatever the build's -march; it only runs when
// available() said so. Only raw pointers and intrinsics are used in this region, so no inline
// library function is instantiated with the wider target.
#if defined(__clang__)
#pragma clang attribute push(__attribute__((target("avx2,fma,bmi2,avx512f,avx512bw,avx512vl,avx512dq,avx512bf16"))), \
                             apply_to = function)
#else
#pragma GCC push_options
#pragma GCC target("avx2,fma,bmi2,avx512f,avx512bw,avx512vl,avx512dq,avx512bf16")
#endif

namespace {

// Pairs and bf16 rows are read from buffers allocated as other types (the MLP context's float
// buffers): may_alias keeps the compiler from assuming they cannot overlap.
typedef uint32_t __attribute__((may_alias)) u32a;
typedef uint16_t __attribute__((may_alias)) u16a;

inline __mmask16 mask_first(int k) { return k >= 16 ? __mmask16(0xFFFF) : __mmask16((1u << (k > 0 ? k : 0)) - 1u); }

inline __m512 dp(__m512 acc, __m512i a, __m512i b) { return _mm512_dpbf16_ps(acc, (__m512bh)a, (__m512bh)b); }

inline __m256i cvt_bf16(__m512 v) { return (__m256i)_mm512_cvtneps_pbh(v); }

// Rows r and r + 1 (16 columns each) as one interleaved vector of 16 pairs: word 2i = a0[i],
// word 2i + 1 = a1[i].
inline __m512i interleave_bf16(__m512 a0, __m512 a1) {
  alignas(64) static const uint16_t kIdx[32] = {0, 16, 1, 17, 2,  18, 3,  19, 4,  20, 5,  21, 6,  22, 7,  23,
                                                8, 24, 9, 25, 10, 26, 11, 27, 12, 28, 13, 29, 14, 30, 15, 31};
  const __m512i w = (__m512i)_mm512_cvtne2ps_pbh(a1, a0);  // words 0-15 from a0, 16-31 from a1
  return _mm512_permutexvar_epi16(_mm512_load_si512(kIdx), w);
}

// Register block: acc[p][v] = init(row r0 + p, col c0 + 16 v) + sum_k dot2(A pair (r0 + p, k),
// B pair (k, c0 + 16 v + lane)). A pair (r, k) sits at A[r * a_rs + k * a_ks]; B pair (k, c) at
// B[k * ldb + c]; the last vector is masked to `last`. The epilogue gets rows two at a time,
// epi.pair(r, c, acc_r, acc_r+1, mask) (r even: the interleaved layouts pair rows 2q, 2q + 1),
// and a lone last row (odd P, weight-gradient rows only) as epi(r, c, acc, mask).
template <int P, int NV, class Init, class Epi>
inline void dp_block(int r0, int c0, const u32a* __restrict A, size_t a_rs, size_t a_ks, const u32a* __restrict B,
                     size_t ldb, int K2, __mmask16 last, const Init& init, const Epi& epi) {
  __m512 acc[P][NV];
#pragma GCC unroll 16
  for (int p = 0; p < P; ++p)
#pragma GCC unroll 4
    for (int v = 0; v < NV; ++v) acc[p][v] = init(r0 + p, c0 + 16 * v, v == NV - 1 ? last : __mmask16(0xFFFF));
  const u32a* a = A + size_t(r0) * a_rs;
  const u32a* b = B + c0;
  for (int k = 0; k < K2; ++k) {
    __m512i bv[NV];
#pragma GCC unroll 4
    for (int v = 0; v < NV; ++v)
      bv[v] = v == NV - 1 ? _mm512_maskz_loadu_epi32(last, b + 16 * v) : _mm512_loadu_si512(b + 16 * v);
#pragma GCC unroll 16
    for (int p = 0; p < P; ++p) {
      const __m512i av = _mm512_set1_epi32(int(a[size_t(p) * a_rs]));
#pragma GCC unroll 4
      for (int v = 0; v < NV; ++v) acc[p][v] = dp(acc[p][v], av, bv[v]);
    }
    a += a_ks;
    b += ldb;
  }
#pragma GCC unroll 8
  for (int p = 0; p + 1 < P; p += 2)
#pragma GCC unroll 4
    for (int v = 0; v < NV; ++v)
      epi.pair(r0 + p, c0 + 16 * v, acc[p][v], acc[p + 1][v], v == NV - 1 ? last : __mmask16(0xFFFF));
  if constexpr (P % 2 == 1) {
#pragma GCC unroll 4
    for (int v = 0; v < NV; ++v) epi(r0 + P - 1, c0 + 16 * v, acc[P - 1][v], v == NV - 1 ? last : __mmask16(0xFFFF));
  }
}

// Points per block for nv column vectors: accumulators + operands within 32 zmm (all even).
constexpr int rows_for(int nv) { return nv == 4 ? 6 : nv == 3 ? 8 : nv == 2 ? 12 : 16; }

template <int NV, int P, class Init, class Epi>
inline void dp_rows_rem(int r, int r0, int c0, const u32a* A, size_t a_rs, size_t a_ks, const u32a* B, size_t ldb,
                        int K2, __mmask16 last, const Init& init, const Epi& epi) {
  if constexpr (P >= 1) {
    if (r == P)
      dp_block<P, NV>(r0, c0, A, a_rs, a_ks, B, ldb, K2, last, init, epi);
    else
      dp_rows_rem<NV, P - 1>(r, r0, c0, A, a_rs, a_ks, B, ldb, K2, last, init, epi);
  }
}

// kRowTail: n_rows may be anything (weight-gradient rows); else n_rows is a multiple of every
// block height (the 96-point tiles) and no remainder blocks are instantiated.
template <bool kRowTail, int NV, class Init, class Epi>
inline void dp_rows(int n_rows, int c0, const u32a* A, size_t a_rs, size_t a_ks, const u32a* B, size_t ldb, int K2,
                    __mmask16 last, const Init& init, const Epi& epi) {
  constexpr int P = rows_for(NV);
  static_assert(kTileRows % P == 0, "tiles are whole blocks");
  int r = 0;
  for (; r + P <= n_rows; r += P) dp_block<P, NV>(r, c0, A, a_rs, a_ks, B, ldb, K2, last, init, epi);
  if constexpr (kRowTail)
    if (r < n_rows) dp_rows_rem<NV, P - 1>(n_rows - r, r, c0, A, a_rs, a_ks, B, ldb, K2, last, init, epi);
}

// C[r, c] = epi(init(r, c) + sum_k dot2(A pair (r, k), B pair (k, c))), r < n_rows, c < n_cols.
template <bool kRowTail, class Init, class Epi>
void dp_gemm(int n_rows, int n_cols, const void* A, size_t a_rs, size_t a_ks, const void* B, size_t ldb, int K2,
             const Init& init, const Epi& epi) {
  const u32a* a = static_cast<const u32a*>(A);
  const u32a* b = static_cast<const u32a*>(B);
  for (int c0 = 0; c0 < n_cols; c0 += 64) {
    const int rem = n_cols - c0;
    const int nv = rem >= 64 ? 4 : (rem + 15) / 16;
    const __mmask16 last = mask_first(rem - (nv - 1) * 16);
    switch (nv) {
      case 1: dp_rows<kRowTail, 1>(n_rows, c0, a, a_rs, a_ks, b, ldb, K2, last, init, epi); break;
      case 2: dp_rows<kRowTail, 2>(n_rows, c0, a, a_rs, a_ks, b, ldb, K2, last, init, epi); break;
      case 3: dp_rows<kRowTail, 3>(n_rows, c0, a, a_rs, a_ks, b, ldb, K2, last, init, epi); break;
      default: dp_rows<kRowTail, 4>(n_rows, c0, a, a_rs, a_ks, b, ldb, K2, last, init, epi); break;
    }
  }
}

struct ZeroInit {
  __m512 operator()(int, int, __mmask16) const { return _mm512_setzero_ps(); }
};

// fp32 accumulators read from / written back to D [.., ldd] (the weight gradient), or plain
// fp32 results (z, dL/dx).
struct LoadInit {
  const float* d;
  size_t ldd;
  __m512 operator()(int r, int c, __mmask16 m) const { return _mm512_maskz_loadu_ps(m, d + size_t(r) * ldd + c); }
};
struct StoreF32 {
  float* d;
  size_t ldd;
  void operator()(int r, int c, __m512 acc, __mmask16 m) const { _mm512_mask_storeu_ps(d + size_t(r) * ldd + c, m, acc); }
  void pair(int r, int c, __m512 a0, __m512 a1, __mmask16 m) const {
    (*this)(r, c, a0, m);
    (*this)(r + 1, c, a1, m);
  }
};

// bf16 results in both layouts: point-major pm [rows, ld] (the next product's broadcast
// operand) and, when il is not null, interleaved il [rows / 2, ld] (a weight gradient's operand).
// Relu: max(acc, 0) (forward). ReluGrad: zero where the ReLU output H, interleaved like il, is
// <= 0 (backward; bf16 > 0 exactly when its bits as int16 are > 0).
template <bool kRelu, bool kReluGrad>
struct StoreBf16 {
  u16a* pm;
  u32a* il;
  size_t ld;
  const u32a* h = nullptr;
  void pair(int r, int c, __m512 a0, __m512 a1, __mmask16 m) const {
    if constexpr (kRelu) {
      a0 = _mm512_maskz_max_ps(0xFFFF, a0, _mm512_setzero_ps());
      a1 = _mm512_maskz_max_ps(0xFFFF, a1, _mm512_setzero_ps());
    }
    if constexpr (kReluGrad) {
      const __m512i hv = _mm512_maskz_loadu_epi32(m, h + size_t(r / 2) * ld + c);
      const uint32_t pos = _mm512_cmpgt_epi16_mask(hv, _mm512_setzero_si512());
      a0 = _mm512_maskz_mov_ps(__mmask16(_pext_u32(pos, 0x55555555u)), a0);
      a1 = _mm512_maskz_mov_ps(__mmask16(_pext_u32(pos, 0xAAAAAAAAu)), a1);
    }
    _mm256_mask_storeu_epi16(pm + size_t(r) * ld + c, m, cvt_bf16(a0));
    _mm256_mask_storeu_epi16(pm + size_t(r + 1) * ld + c, m, cvt_bf16(a1));
    if (il) _mm512_mask_storeu_epi32(il + size_t(r / 2) * ld + c, m, interleave_bf16(a0, a1));
  }
};

// fp32 [rows, n] (ldx) -> bf16 point-major pm [rows, ld] (when not null) and interleaved il
// [rows / 2, ld] (when not null), ld = even(n), pad column zero. rows even.
void rows_to_bf16(const float* x, int rows, int n, size_t ldx, u16a* pm, u32a* il, int ld) {
  for (int r = 0; r < rows; r += 2)
    for (int c0 = 0; c0 < ld; c0 += 16) {
      const __mmask16 ml = mask_first(n - c0), ms = mask_first(ld - c0);
      const __m512 a0 = _mm512_maskz_loadu_ps(ml, x + size_t(r) * ldx + c0);
      const __m512 a1 = _mm512_maskz_loadu_ps(ml, x + size_t(r + 1) * ldx + c0);
      if (pm) {
        _mm256_mask_storeu_epi16(pm + size_t(r) * ld + c0, ms, cvt_bf16(a0));
        _mm256_mask_storeu_epi16(pm + size_t(r + 1) * ld + c0, ms, cvt_bf16(a1));
      }
      if (il) _mm512_mask_storeu_epi32(il + size_t(r / 2) * ld + c0, ms, interleave_bf16(a0, a1));
    }
}

// Raw views of the packed weights and scratch, so no library code is instantiated in this region.
struct RawWeights {
  const uint32_t* pairs;
  const size_t* offset;
};
struct RawScratch {
  uint16_t* xb;
  uint16_t* hid[2];
  uint16_t* cur_pm[2];
  uint32_t* cur_i;
  uint32_t* in_i;
};

void forward_tile_impl(const Shape& s, const RawWeights& w, const float* x, uint32_t* const* hidden, float* z,
                       const RawScratch& scratch) {
  const int L = s.n_layers, n_in = s.dims[0], n_out = s.dims[L];
  rows_to_bf16(x, kTileRows, n_in, size_t(n_in), scratch.xb, nullptr, even(n_in));
  const u16a* in = scratch.xb;
  int ld_in = even(n_in);
  for (int l = 0; l + 1 < L; ++l) {
    const int ld_out = even(s.dims[l + 1]);
    u16a* out = scratch.hid[l & 1];
    // n_cols includes the pad column: its packed weights are 0, so it stores 0.
    dp_gemm<false>(kTileRows, ld_out, in, size_t(ld_in / 2), 1, w.pairs + w.offset[l], size_t(ld_out), ld_in / 2,
                   ZeroInit{}, StoreBf16<true, false>{out, hidden ? hidden[l] : nullptr, size_t(ld_out)});
    in = out;
    ld_in = ld_out;
  }
  dp_gemm<false>(kTileRows, n_out, in, size_t(ld_in / 2), 1, w.pairs + w.offset[L - 1], size_t(even(n_out)),
                 ld_in / 2, ZeroInit{}, StoreF32{z, size_t(n_out)});
}

void backward_tile_impl(const Shape& s, const RawWeights& w, const float* dz, const float* x,
                        const uint32_t* const* hidden, float* dw, float* dx, const RawScratch& scratch) {
  const int L = s.n_layers, n_out = s.dims[L];
  int ld_cur = even(n_out);
  rows_to_bf16(dz, kTileRows, n_out, size_t(n_out), scratch.cur_pm[0], scratch.cur_i, ld_cur);
  const u16a* cur = scratch.cur_pm[0];
  int which = 0;
  for (int l = L - 1; l >= 0; --l) {
    const int ni = s.dims[l], no = s.dims[l + 1], ld_in = even(ni);
    const u32a* in_i = l > 0 ? hidden[l - 1] : nullptr;
    if (l == 0) {
      rows_to_bf16(x, kTileRows, ni, size_t(ni), nullptr, scratch.in_i, ld_in);
      in_i = scratch.in_i;
    }
    // dW_l [no, ni] += sum over point pairs q of dz pair (q, r) * input pair (q, c).
    float* d = dw + s.offsets[l];
    dp_gemm<true>(no, ni, scratch.cur_i, 1, size_t(ld_cur), in_i, size_t(ld_in), kTileRows / 2,
                  LoadInit{d, size_t(ni)}, StoreF32{d, size_t(ni)});
    if (l > 0) {
      // dL/dz of layer l - 1, point-major (next product) and interleaved (next weight gradient;
      // cur_i is free again: this layer's weight gradient is done).
      which ^= 1;
      u16a* next = scratch.cur_pm[which];
      dp_gemm<false>(kTileRows, ld_in, cur, size_t(ld_cur / 2), 1, w.pairs + w.offset[l], size_t(ld_in), ld_cur / 2,
                     ZeroInit{}, StoreBf16<false, true>{next, scratch.cur_i, size_t(ld_in), in_i});
      cur = next;
      ld_cur = ld_in;
    } else if (dx) {
      dp_gemm<false>(kTileRows, ni, cur, size_t(ld_cur / 2), 1, w.pairs + w.offset[0], size_t(ld_in), ld_cur / 2,
                     ZeroInit{}, StoreF32{dx, size_t(ni)});
    }
  }
}

}  // namespace

#if defined(__clang__)
#pragma clang attribute pop
#else
#pragma GCC pop_options
#endif

namespace {
RawWeights raw(const PackedWeights& w) { return {w.pairs.data(), w.offset.data()}; }
RawScratch raw(TileScratch& t) {
  return {t.xb.data(), {t.hid[0].data(), t.hid[1].data()}, {t.cur_pm[0].data(), t.cur_pm[1].data()}, t.cur_i.data(),
          t.in_i.data()};
}
}  // namespace

void forward_tile(const Shape& s, const PackedWeights& w, const float* x, uint32_t* const* hidden, float* z,
                  TileScratch& scratch) {
  forward_tile_impl(s, raw(w), x, hidden, z, raw(scratch));
}

void backward_tile(const Shape& s, const PackedWeights& w, const float* dz, const float* x,
                   const uint32_t* const* hidden, float* dw, float* dx, TileScratch& scratch) {
  backward_tile_impl(s, raw(w), dz, x, hidden, dw, dx, raw(scratch));
}

#endif  // PLENO_MLP_BF16_KERNELS

}  // namespace pleno::mlp_bf16
