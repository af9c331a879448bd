// The ngp field's inference path: large batches go through in chunks (core/nerf/ngp_field.cpp) and
// must give exactly what one pass over the whole batch gives, for forward and density alike.
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

#include "core/nerf/field.h"

namespace pleno {
namespace {

TEST(NgpField, ChunkedInferenceEqualsOnePass) {
  nlohmann::json cfg = default_field_config("ngp");
  cfg["grid"]["log2_hashmap_size"] = 14;  // small table: the test is about batching, not capacity
  const std::unique_ptr<Field> f = make_field(cfg);
  std::vector<float> params(f->n_params());
  f->init_params(params.data(), 7);
  // Not a multiple of any chunk size, and more than two chunks.
  const int64_t n = 2 * 65536 + 4321;
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(0.0f, 1.0f), d(-1.0f, 1.0f);
  std::vector<float> pos(static_cast<size_t>(n) * 3), dir(static_cast<size_t>(n) * 3);
  for (float& p : pos) p = u(rng);
  for (int64_t i = 0; i < n; ++i) {
    float x = d(rng), y = d(rng), z = d(rng);
    const float len = std::sqrt(x * x + y * y + z * z) + 1e-6f;
    dir[size_t(i) * 3] = x / len, dir[size_t(i) * 3 + 1] = y / len, dir[size_t(i) * 3 + 2] = z / len;
  }
  // need_context = true evaluates the whole batch in one pass (training keeps the context).
  std::vector<float> s1(static_cast<size_t>(n)), c1(static_cast<size_t>(n) * 3), s2(static_cast<size_t>(n)),
      c2(static_cast<size_t>(n) * 3), s3(static_cast<size_t>(n));
  f->forward(pos.data(), dir.data(), n, params.data(), s1.data(), c1.data(), true);
  f->forward(pos.data(), dir.data(), n, params.data(), s2.data(), c2.data(), false);
  f->density(pos.data(), n, params.data(), s3.data());
  for (int64_t i = 0; i < n; ++i) {
    ASSERT_EQ(s1[size_t(i)], s2[size_t(i)]) << i;
    ASSERT_EQ(s1[size_t(i)], s3[size_t(i)]) << i;
    for (int c = 0; c < 3; ++c) ASSERT_EQ(c1[size_t(i) * 3 + c], c2[size_t(i) * 3 + c]) << i;
  }
}

}  // namespace
}  // namespace pleno
