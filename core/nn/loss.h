#pragma once
// Losses between predictions and targets, and PSNR.
//
// Convention: a loss over n elements is the MEAN of its per-element terms,
//   L = (1/n) sum_i l(r_i),  r_i = pred_i - target_i,
// and the gradient written is dL/dpred_i = l'(r_i) / n, so losses of batches of different size are
// comparable and a learning rate does not depend on the batch size.
//   l2:    l(r) = r^2                       (so the L2 loss IS the MSE; l' = 2 r)
//   huber: l(r) = r^2 / 2            |r| <= delta
//               = delta (|r| - delta/2)  otherwise   (l' = clamp(r, -delta, delta))
// Sums are accumulated in double over fixed chunks of elements, added in chunk order: the value
// is the same for any thread count.
#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>

namespace pleno {

enum class LossType { kL2, kHuber };

struct LossConfig {
  LossType type = LossType::kL2;
  float huber_delta = 0.1f;  // in the units of the predictions
};
// {"type": "l2"} or {"type": "huber", "delta": 0.1}; throws pleno::Error naming the field.
LossConfig loss_config_from_json(const nlohmann::json& j);
nlohmann::json to_json(const LossConfig& c);

// Each returns L; d_pred [n] (may be null) receives dL/dpred (overwritten, not accumulated).
double l2_loss(const float* pred, const float* target, int64_t n, float* d_pred);
double huber_loss(const float* pred, const float* target, int64_t n, float delta, float* d_pred);
double compute_loss(const LossConfig& cfg, const float* pred, const float* target, int64_t n, float* d_pred);

// Mean squared error (double accumulation); pred values are used as given (no clamping).
double mse(const float* pred, const float* target, int64_t n);


}  // namespace pleno
