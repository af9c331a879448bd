// The error map of pixel selection: cells follow the recorded errors, picks are proportional to
// them, and every pixel belongs to exactly the cell whose pixel range holds it.
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "core/nerf/error_map.h"

namespace pleno {
namespace {

TEST(ErrorMap, PicksCellsInProportionToTheirError) {
  ErrorMap m(2, 2);  // 8 cells, all 1
  ASSERT_EQ(m.cells(), 8);
  // Uniform to start: u in [k/8, (k+1)/8) picks cell k.
  for (int k = 0; k < 8; ++k) EXPECT_EQ(m.pick((k + 0.5) / 8.0), k);
  // Cell 5 to error 8 (keep 0: the value is replaced), the rest 1: it holds 8/15 of the mass.
  m.record(5, 8.0f, 0.0f);
  m.rebuild();
  int hits = 0;
  const int n = 15000;
  for (int i = 0; i < n; ++i) hits += m.pick((i + 0.5) / n) == 5;
  EXPECT_NEAR(double(hits) / n, 8.0 / 15.0, 1e-3);
  // The running mean, and errors that are not finite or negative are not recorded as such.
  m.record(5, 0.0f, 0.75f);
  EXPECT_FLOAT_EQ(m.value(5), 6.0f);
  m.record(5, std::nanf(""));
  EXPECT_FLOAT_EQ(m.value(5), 6.0f);
  m.record(99, 1.0f);  // outside: ignored
  // All zero: uniform picks.
  ErrorMap z(1, 2, 0.0f);
  EXPECT_EQ(z.pick(0.1), 0);
  EXPECT_EQ(z.pick(0.9), 3);
}

TEST(ErrorMap, PixelRangesPartitionEachView) {
  for (int res : {1, 3, 7, 64}) {
    const ErrorMap m(3, res);
    for (const auto& [w, h] : std::vector<std::pair<int, int>>{{5, 4}, {400, 400}, {37, 91}}) {
      std::vector<int> owner(size_t(w) * h, -1);
      for (int64_t c = 0; c < int64_t(res) * res; ++c) {
        const int64_t cell = 2 * int64_t(res) * res + c;  // in view 2
        ASSERT_EQ(m.view_of(cell), 2);
        int x0, x1, y0, y1;
        m.pixels(cell, w, h, &x0, &x1, &y0, &y1);
        ASSERT_TRUE(x0 >= 0 && x0 < x1 && x1 <= w && y0 >= 0 && y0 < y1 && y1 <= h) << res << " " << w << "x" << h;
        for (int y = y0; y < y1; ++y)
          for (int x = x0; x < x1; ++x) {
            // Where the cells are wider than a pixel, a cell's pixels are exactly those mapped to it.
            if (res <= std::min(w, h)) {
              EXPECT_EQ(m.cell_of(2, x, y, w, h), cell);
              EXPECT_EQ(owner[size_t(y) * w + x], -1);
            }
            owner[size_t(y) * w + x] = int(c);
          }
      }
      if (res <= std::min(w, h)) {
        for (int o : owner) EXPECT_GE(o, 0);
      }
    }
  }
}

}  // namespace
}  // namespace pleno
