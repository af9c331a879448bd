#pragma once
// The 2D image-fitting exercise as a reusable, step-by-step training loop (the CLI runs it to
// the end; the GUI can call step() from its training thread).
//
// Model: pixel centre (x, y) = ((i + 0.5) / W, (j + 0.5) / H) in [0, 1]^2 -> encoding -> MLP ->
// sigmoid -> RGB, trained with Adam on an L2 (or Huber) loss. Encodings:
//   none: the MLP sees [x, y, 1];
//   pe:   frequency encoding with L octaves and the raw input, plus a constant 1: [x, y,
//         sin/cos(pi 2^k x), sin/cos(pi 2^k y), 1] (2 + 4L + 1 inputs);
//   hash: a 2D multiresolution hash grid (default 16 levels x 2 features, 2^20 rows, base 16,
//         finest = the image's larger side), no constant (the table can learn any offset).
// The constant 1 stands in for the first-layer biases our MLP does not have (tiny-cuda-nn pads
// its encodings with ones for the same reason). The MLP has biases nowhere else, as tcnn.
// Batches: full batch (every pixel every step) or `batch` pixels drawn uniformly with
// replacement from a splitmix64 stream seeded by (seed, step): deterministic for a given seed
// and thread count.
// Targets are RGB in [0, 1]: callers normalise HDR images first (see normalise_for_fit).
#include <chrono>
#include <cstdint>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "core/image/image.h"
#include "core/nn/loss.h"
#include "core/nn/mlp.h"
#include "core/nn/module.h"
#include "core/nn/optimizer.h"

namespace pleno {

enum class FitEncoding { kNone, kFrequency, kHashGrid };
FitEncoding fit_encoding_from_string(const std::string& s);  // "none" | "pe" | "hash"; throws pleno::Error
const char* fit_encoding_name(FitEncoding e);                 // "none" | "pe" | "hash"

struct ImageFitConfig {
  FitEncoding encoding = FitEncoding::kFrequency;
  int pe_octaves = 6;
  int hidden = 0;             // MLP width; 0 = default: 128 for none/pe, 64 for hash
  int layers = -1;            // hidden layers (n_hidden_layers); -1 = default: 3 for none/pe, 2 for hash
  float lr = 0;               // 0 = default: 1e-3 for none/pe, 1e-2 for hash
  int64_t batch = -1;         // 0 = full batch, -1 = default: full for none/pe, 2^16 for hash
  uint64_t seed = 0;
  // MLP matrix products (core/nn/mlp.h): bf16 runs them as bf16 dot products with fp32
  // accumulation where the CPU has avx512_bf16 (else fp32). Unset = default: bf16 for none/pe
  // (measured on starry_night.jpg, 10,000 iterations: 41.4 dB against 42.5 dB in fp32, 1.8x
  // faster), fp32 for hash.
  std::optional<Precision> precision;
  LossConfig loss;
  // Hash grid (encoding hash).
  int hash_levels = 16, hash_features = 2, hash_log2_size = 20, hash_base = 16;
  int hash_finest = 0;        // 0 = max(width, height) of the target
  nlohmann::json to_json() const;
};

struct ImageFitStepResult {
  int64_t iteration = 0;  // steps done, including this one
  double loss = 0;        // of this step's batch, before the update
  double batch_psnr = 0;  // psnr_from_mse of this batch's MSE, before the update
  double seconds = 0;     // cumulative training wall-clock seconds (excludes evaluate/render)
  bool skipped = false;   // the optimiser refused a non-finite gradient
};

// HDR handling for the fit: returns the scale s >= 1 the image is divided by so that every
// value lies in [0, 1] (s = max value when it exceeds 1, else 1), and the RGB [0, 1] target.
// Grey images are replicated to RGB; alpha is dropped.
ImageF rgb_target_for_fit(const ImageF& img, float* scale_out);

class ImageFitter {
 public:
  // target: RGB, values in [0, 1]. Throws pleno::Error on bad config or an empty image.
  ImageFitter(const ImageF& target, const ImageFitConfig& config);
  ~ImageFitter();

  ImageFitStepResult step();
  // The current model over every pixel, clamped to [0, 1]: [H, W, 3].
  ImageF render() const;
  // PSNR (dB, peak 1) of render() against the target over the whole image.
  double evaluate_psnr() const;

  int64_t iteration() const { return m_iteration; }
  double train_seconds() const { return m_seconds; }
  const ImageFitConfig& config() const { return m_cfg; }
  size_t n_params() const { return m_params.size(); }
  nlohmann::json model_config() const;  // {"encoding": ..., "mlp": ...}
  double flops_per_pixel_step() const;  // forward + backward FLOPs of the MLP per pixel
  Precision mlp_precision() const;      // the precision the MLP runs in (bf16 only where available)

 private:
  // MLP input rows for pixel indices (or all pixels when idx is null): [n, m_mlp_in].
  void mlp_input(const uint32_t* idx, int64_t n, float* out, std::unique_ptr<ModuleContext>* enc_ctx,
                 const float* coords) const;
  void predict_all(float* rgb) const;

  ImageF m_target;
  ImageFitConfig m_cfg;
  std::unique_ptr<Module> m_encoding;  // null for none
  std::unique_ptr<Module> m_mlp;
  int m_enc_out = 0, m_mlp_in = 0;
  bool m_constant_input = true;
  std::vector<float> m_params, m_grads;  // [encoding params | MLP params]
  std::unique_ptr<Adam> m_adam;
  std::vector<float> m_coords;           // [n_pixels, 2]
  std::vector<float> m_static_input;     // full-batch MLP input when the encoding has no params
  // Step buffers reused between steps.
  std::vector<float> m_in, m_pred, m_dpred, m_din, m_denc, m_batch_coords, m_batch_target;
  std::vector<uint32_t> m_idx;
  int64_t m_iteration = 0;
  double m_seconds = 0;
};

}  // namespace pleno
