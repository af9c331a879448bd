#pragma once
// Adam over one flat parameter vector split into ParamGroups (core/nn/module.h), with learning-rate
// schedules and non-finite gradient protection.
//
// One step, per entry i with gradient g_i (t = the step number, from 1):
//   if the group has weight_decay:  g_i += weight_decay * p_i          (L2 decay, not AdamW)
//   m_i = beta1 m_i + (1 - beta1) g_i;   v_i = beta2 v_i + (1 - beta2) g_i^2
//   p_i -= lr(t) * (m_i / (1 - beta1^t)) / (sqrt(v_i / (1 - beta2^t)) + eps)
// Sparse groups (hash tables): an entry whose raw gradient is exactly 0 this step is skipped
// entirely - its m, v and p are unchanged. Each row of a sparse group (ParamGroup::row entries:
// a hash table row's features) keeps its own step counter t_r, counting the steps that touched
// any of its entries, for the bias correction: a row first touched at step 5000 gets the same
// first update as at step 1 (tiny-cuda-nn keeps a counter per parameter; a row's features are
// touched together, so one counter a row gives the same updates for a quarter of the counters'
// memory traffic). Dense groups use the global t. The bias factors 1 / (1 - beta^t) come from
// tables, except in the AVX-512 path for rows that divide 16 (the hash grids'), which computes
// them from the rows' counters (within 1e-6 of the tables; gathering them was 40% of its time).
// Parameters outside every group are trained as a dense group without decay.
// Non-finite gradients: if any gradient entry is NaN or inf the whole step is skipped (nothing
// changes, not even the step counter or the schedule) and skipped_steps() counts it.
// Threads: the update is elementwise, split over ThreadPool::global(); results do not depend on
// the thread count.
#include <cstdint>
#include <nlohmann/json.hpp>
#include <vector>

#include "core/nn/module.h"

namespace pleno {

enum class LrScheduleType {
  kConstant,     // lr
  kStep,         // lr * gamma^floor(max(0, t - start) / interval)
  kExponential,  // lr * gamma^(max(0, t - start) / interval)    (smooth decay)
};

struct LrSchedule {
  LrScheduleType type = LrScheduleType::kConstant;
  int64_t interval = 1000;  // steps per factor gamma
  double gamma = 0.1;       // factor per interval
  int64_t start = 0;        // steps before decay begins
  // Multiplier of the base learning rate for the step with 0-based index `step` (0 = first step).
  double factor(int64_t step) const;
};

struct AdamConfig {
  float lr = 1e-2f;
  float beta1 = 0.9f;
  float beta2 = 0.99f;
  float eps = 1e-15f;        // instant-ngp's value: gradients of hash entries can be tiny
  float weight_decay = 0.0f;  // L2 coefficient, applied to groups with weight_decay only
  LrSchedule schedule;
};
// {"lr": 1e-2, "beta1": 0.9, "beta2": 0.99, "eps": 1e-15, "weight_decay": 0,
//  "schedule": {"type": "constant" | "step" | "exponential", "interval": 1000, "gamma": 0.1, "start": 0}}
// Missing keys keep their defaults; throws pleno::Error naming the field.
AdamConfig adam_config_from_json(const nlohmann::json& j);
nlohmann::json to_json(const AdamConfig& c);

class Adam {
 public:
  // groups must not overlap and must lie inside [0, n_params); throws pleno::Error otherwise.
  Adam(size_t n_params, std::vector<ParamGroup> groups, const AdamConfig& config);

  // params, grads: [n_params]. Returns false when the step was skipped for a non-finite gradient.
  bool step(float* params, const float* grads);
  // step(), and grads is all zero afterwards (whether the step was applied or skipped): the
  // update clears each gradient as it reads it, instead of the caller's separate pass over the
  // whole array before the next accumulation.
  bool step_and_clear(float* params, float* grads);

  int64_t steps() const { return m_steps; }                 // applied steps
  int64_t skipped_steps() const { return m_skipped; }       // steps refused for NaN/inf
  double learning_rate() const;                              // lr of the next step
  const AdamConfig& config() const { return m_cfg; }
  // Hyper-parameters may change between steps (GUI); moments and counters are kept.
  void set_config(const AdamConfig& config) { m_cfg = config; }
  size_t n_params() const { return m_n; }

  // State for snapshots: moments [n_params], the step counters of the sparse groups' rows in
  // group order.
  const std::vector<float>& first_moment() const { return m_m; }
  const std::vector<float>& second_moment() const { return m_v; }
  const std::vector<uint32_t>& sparse_row_steps() const { return m_row_steps; }
  // Counters one per sparse entry (how snapshots before row counters stored them) have the length
  // sparse_entry_count() and become one per row, the row's largest.
  size_t sparse_entry_count() const { return m_sparse_entries; }
  void set_state(int64_t steps, int64_t skipped, std::vector<float> m, std::vector<float> v,
                 std::vector<uint32_t> row_steps);

 private:
  struct Segment {
    size_t offset, size;
    bool decay, sparse;
    size_t row_step_offset;  // into m_row_steps (sparse only)
    int row;                 // entries per row (sparse only)
  };
  void ensure_bias_tables(int64_t t);
  bool update(float* params, const float* grads, float* clear);

  size_t m_n;
  AdamConfig m_cfg;
  std::vector<Segment> m_segments;  // sorted, covering [0, n) without gaps
  std::vector<float> m_m, m_v;
  std::vector<uint32_t> m_row_steps;
  size_t m_sparse_entries = 0;
  // 1 / (1 - beta^t) for t = 0..: per-entry step counters look them up instead of calling pow.
  std::vector<float> m_bias1, m_bias2;
  float m_bias_beta1 = -1, m_bias_beta2 = -1;
  int64_t m_steps = 0, m_skipped = 0;
};

}  // namespace pleno
