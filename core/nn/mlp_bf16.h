#pragma once
// bf16 matrix products of the fused MLP (precision "bf16"): vdpbf16ps (AVX512_BF16) multiplies
// pairs of bf16 values and accumulates into fp32, 32 products per zmm instruction against 16
// fp32 FMAs, so the products run at up to twice the fp32 rate. Internal to core/nn/mlp.cpp.
//
// What is bf16 and what is not: weights (rounded from the fp32 master weights on every call),
// the first layer's input, the hidden activations the forward saves, and the gradients flowing
// between layers are bf16 (8-bit mantissa, relative rounding 2^-9); every sum is accumulated in
// fp32, the output z, dL/dx and the weight gradients (summed over all points of a thread in
// fp32 registers and buffers) are fp32. That is the usual mixed-precision recipe: forward,
// input gradient and weight gradient products all in bf16 with fp32 accumulation.
//
// Layouts (bf16 as uint16_t, a "pair" = two bf16 in one uint32_t, low half first):
//   point-major  [rows, ld] bf16, ld = even(width), the pad column (odd widths) is 0: one
//                pair = two consecutive features of one point, the broadcast operand.
//   interleaved  [rows / 2, ld] pairs: pair (q, c) = (row 2q, col c), (row 2q + 1, col c);
//                the weight gradient sums over points, so both of its operands pair points.
//   packed W     forward [ceil(in / 2), even(out)] pairs of W^T (two inputs, one output);
//                backward [ceil(out / 2), even(in)] pairs of W (two outputs, one input);
//                zero where an index is past the matrix.
// The forward saves the hidden activations interleaved (the backward needs them for the weight
// gradient, and takes the ReLU pattern from the same values); the forward's next layer reads a
// point-major copy kept in tile scratch. Tiles are kTileRows (96) points, the same as the fp32 path; padded rows must be zero in the
// inputs of backward_tile (dz) so they add nothing to the weight gradient.
#include <cstddef>
#include <cstdint>
#include <vector>

namespace pleno::mlp_bf16 {

// Points per tile (= mlp_kernels::kTileRows; even, so point pairs never straddle tiles).
constexpr int kTileRows = 96;

inline int even(int n) { return n + (n & 1); }

// True when this binary has the kernels (x86-64 GCC/Clang) and the CPU reports avx512f,
// avx512bw, avx512vl, avx512_bf16 and bmi2 (checked once, at run time: a portable build works too).
bool available();

// Round to nearest even, NaN kept NaN (the scalar conversion used for weights).
uint16_t to_bf16(float f);
float from_bf16(uint16_t h);

// The network's shape: dims [n_layers + 1], offsets [n_layers] of W_l [dims[l+1], dims[l]] in
// the fp32 parameter vector.
struct Shape {
  int n_layers = 0;
  const int* dims = nullptr;
  const size_t* offsets = nullptr;
};

struct PackedWeights {
  std::vector<uint32_t> pairs;
  std::vector<size_t> offset;  // [n_layers]: first pair of layer l
};
void pack_forward(const Shape& s, const float* params, PackedWeights& out);
void pack_backward(const Shape& s, const float* params, PackedWeights& out);

// Per-thread scratch of the tile kernels (sized for one shape).
struct TileScratch {
  explicit TileScratch(const Shape& s);
  std::vector<uint16_t> xb;          // [kTileRows, even(n_in)] first-layer input
  std::vector<uint16_t> hid[2];      // forward: ping-pong point-major hidden tiles
  std::vector<uint16_t> cur_pm[2];   // backward: ping-pong dL/dz, point-major
  std::vector<uint32_t> cur_i, in_i;  // backward: interleaved dL/dz and first-layer input
};

// Forward of one full tile. x [kTileRows, n_in] fp32; hidden[l] (l < n_layers - 1) receives the
// tile's hidden activations after ReLU, interleaved [kTileRows / 2, even(width)] pairs (what
// the backward's weight gradient reads; hidden null: inference, nothing kept); z [kTileRows,
// n_out] fp32 before the output activation.
void forward_tile(const Shape& s, const PackedWeights& w, const float* x, uint32_t* const* hidden, float* z,
                  TileScratch& scratch);

// Backward of one full tile. dz [kTileRows, n_out] fp32 = dL/dz (zero on padded rows); x and
// hidden as the forward saw and wrote them. ADDS dL/dW into dw (fp32, the parameter layout);
// WRITES dL/dx [kTileRows, n_in] fp32 when dx is not null.
void backward_tile(const Shape& s, const PackedWeights& w, const float* dz, const float* x,
                   const uint32_t* const* hidden, float* dw, float* dx, TileScratch& scratch);

}  // namespace pleno::mlp_bf16
