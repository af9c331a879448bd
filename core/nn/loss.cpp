#include "core/nn/loss.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "core/util/error.h"
#include "core/util/thread_pool.h"

namespace pleno {

namespace {

// Elements per chunk: partial sums are per chunk (not per thread), so the value does not depend
// on the thread count.
constexpr int64_t kChunk = 1 << 14;

template <class F>
double chunked_sum(int64_t n, F term_range) {
  const int64_t n_chunks = (n + kChunk - 1) / kChunk;
  std::vector<double> partial(size_t(std::max<int64_t>(n_chunks, 0)), 0.0);
  auto body = [&](int64_t c0, int64_t c1, int) {
    for (int64_t c = c0; c < c1; ++c) partial[c] = term_range(c * kChunk, std::min(n, (c + 1) * kChunk));
  };
  if (n_chunks <= 2)
    body(0, n_chunks, 0);
  else
    ThreadPool::global().parallel_for(n_chunks, body);
  double s = 0;
  for (double p : partial) s += p;
  return s;
}

}  // namespace

LossConfig loss_config_from_json(const nlohmann::json& j) {
  LossConfig c;
  if (!j.is_object()) throw Error(error_text("", "loss", "expected an object like {\"type\": \"l2\"}"));
  const std::string type = j.value("type", std::string("l2"));
  if (type == "l2") {
    c.type = LossType::kL2;
  } else if (type == "huber") {
    c.type = LossType::kHuber;
    if (j.contains("delta")) {
      if (!j["delta"].is_number() || !(j["delta"].get<double>() > 0))
        throw Error(error_text("", "loss.delta", "expected a positive number, got " + j["delta"].dump()));
      c.huber_delta = j["delta"].get<float>();
    }
  } else {
    throw Error(error_text("", "loss.type", "expected l2 or huber, got \"" + type + "\""));
  }
  return c;
}

nlohmann::json to_json(const LossConfig& c) {
  if (c.type == LossType::kL2) return {{"type", "l2"}};
  return {{"type", "huber"}, {"delta", c.huber_delta}};
}

double l2_loss(const float* pred, const float* target, int64_t n, float* d_pred) {
  if (n <= 0) return 0.0;
  const float scale = float(2.0 / double(n));
  const double s = chunked_sum(n, [&](int64_t b, int64_t e) {
    double acc = 0;
    for (int64_t i = b; i < e; ++i) {
      const float r = pred[i] - target[i];
      acc += double(r) * r;
      if (d_pred) d_pred[i] = scale * r;
    }
    return acc;
  });
  return s / double(n);
}

double huber_loss(const float* pred, const float* target, int64_t n, float delta, float* d_pred) {
  if (n <= 0) return 0.0;
  const float inv_n = float(1.0 / double(n));
  const double s = chunked_sum(n, [&](int64_t b, int64_t e) {
    double acc = 0;
    for (int64_t i = b; i < e; ++i) {
      const float r = pred[i] - target[i];
      const float a = std::abs(r);
      acc += a <= delta ? 0.5 * double(r) * r : double(delta) * (a - 0.5 * double(delta));
      if (d_pred) d_pred[i] = inv_n * std::clamp(r, -delta, delta);
    }
    return acc;
  });
  return s / double(n);
}

double compute_loss(const LossConfig& cfg, const float* pred, const float* target, int64_t n, float* d_pred) {
  return cfg.type == LossType::kL2 ? l2_loss(pred, target, n, d_pred)
                                   : huber_loss(pred, target, n, cfg.huber_delta, d_pred);
}

double mse(const float* pred, const float* target, int64_t n) { return l2_loss(pred, target, n, nullptr); }

}  // namespace pleno
