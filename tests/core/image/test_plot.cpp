#include "core/image/plot.h"

#include <gtest/gtest.h>

#include <cmath>

#include "core/util/error.h"

namespace pleno {
namespace {

int count_colour(const ImageU8& img, std::array<uint8_t, 3> c) {
  int n = 0;
  for (size_t i = 0; i < img.pixel_count(); ++i)
    n += img.data[3 * i] == c[0] && img.data[3 * i + 1] == c[1] && img.data[3 * i + 2] == c[2];
  return n;
}

TEST(Plot, LinearTicksAreNiceAndCoverTheRange) {
  const std::vector<double> t = plot_ticks(0.0, 9.5, false, 5);
  ASSERT_GE(t.size(), 4u);
  EXPECT_DOUBLE_EQ(t[0], 0.0);
  EXPECT_DOUBLE_EQ(t[1] - t[0], 2.0);
  EXPECT_LE(t.back(), 9.5);
  const std::vector<double> u = plot_ticks(13.7, 31.2, false, 6);
  EXPECT_DOUBLE_EQ(u[0], 15.0);
  EXPECT_DOUBLE_EQ(u[1], 20.0);
}

TEST(Plot, LogTicksArePowersOfTen) {
  const std::vector<double> t = plot_ticks(0.5, 2000, true);
  EXPECT_EQ(t, (std::vector<double>{1, 10, 100, 1000}));
  const std::vector<double> f = plot_ticks(1, 50, true);
  EXPECT_EQ(f, (std::vector<double>{1, 2, 5, 10, 20, 50}));
}

TEST(Plot, DrawsSeriesInTheirColoursWithinTheImage) {
  PlotSeries a, b;
  a.name = "rising";
  b.name = "falling";
  a.rgb = {255, 0, 0};
  a.has_colour = true;
  b.rgb = {0, 0, 255};
  b.has_colour = true;
  for (int i = 0; i <= 100; ++i) {
    a.x.push_back(i);
    a.y.push_back(i * 0.3);
    b.x.push_back(i);
    b.y.push_back(30 - i * 0.3);
  }
  PlotOptions o;
  o.title = "Test plot";
  o.x_label = "seconds";
  o.y_label = "PSNR (dB)";
  const ImageU8 img = plot_lines({a, b}, o);
  EXPECT_EQ(img.width, 800);
  EXPECT_EQ(img.height, 500);
  EXPECT_EQ(img.channels, 3);
  EXPECT_GT(count_colour(img, {255, 0, 0}), 500);  // a diagonal across the plot area
  EXPECT_GT(count_colour(img, {0, 0, 255}), 500);
  EXPECT_GT(count_colour(img, {0, 0, 0}), 2000);   // axes, ticks and text
  // Rising line: red near the bottom-left, not at the top-left.
  bool red_top_left = false;
  for (int y = 0; y < 100; ++y)
    for (int x = 0; x < 200; ++x) red_top_left |= img.at(x, y, 0) == 255 && img.at(x, y, 1) == 0;
  EXPECT_FALSE(red_top_left);
}

// The legend goes to the plot area's corner where it hides the fewest series pixels: a curve
// that climbs into the top-right corner (where the legend used to sit) stays whole, and a plot
// whose top right is empty keeps the legend there.
TEST(Plot, LegendAvoidsTheCurves) {
  PlotSeries a;
  a.name = "a curve climbing to the top right";
  a.rgb = {255, 0, 0};
  a.has_colour = true;
  for (int i = 0; i <= 100; ++i) {
    a.x.push_back(i);
    a.y.push_back(i * 0.3);
  }
  PlotOptions o;
  o.legend = false;
  const int whole = count_colour(plot_lines({a}, o), {255, 0, 0});
  o.legend = true;
  const ImageU8 with = plot_lines({a}, o);
  // All of the curve, plus the legend's red swatch.
  EXPECT_GE(count_colour(with, {255, 0, 0}), whole);
  // The legend's frame and text (black, inside the plot area, clear of the axes and their
  // labels): the top-left corner is the empty one for this curve.
  int black_top_left = 0, black_top_right = 0;
  for (int y = 40; y < 150; ++y)
    for (int x = 90; x < o.width - 25; ++x) {
      const bool black = with.at(x, y, 0) == 0 && with.at(x, y, 1) == 0 && with.at(x, y, 2) == 0;
      (x < o.width / 2 ? black_top_left : black_top_right) += black;
    }
  EXPECT_GT(black_top_left, black_top_right);
  // A falling curve leaves the top right empty: the legend stays there.
  for (double& y : a.y) y = 30 - y;
  const ImageU8 falling = plot_lines({a}, o);
  int frame_right = 0;
  for (int y = 40; y < 150; ++y)
    for (int x = o.width / 2; x < o.width - 25; ++x)
      frame_right += falling.at(x, y, 0) == 0 && falling.at(x, y, 1) == 0 && falling.at(x, y, 2) == 0;
  EXPECT_GT(frame_right, 100);
}

TEST(Plot, LogAxesSkipNonPositiveValues) {
  PlotSeries s;
  s.x = {0, 1, 10, 100};
  s.y = {1, -1, 1e-2, 1e-4};
  PlotOptions o;
  o.log_x = o.log_y = true;
  EXPECT_NO_THROW(plot_lines({s}, o));
}

TEST(Plot, TextUsesTheBitmapFont) {
  ImageU8 img(100, 20, 3, 255);
  const int w = draw_text(img, 1, 1, "1.5e-3 dB", {0, 0, 0}, 1);
  EXPECT_EQ(w, 9 * 6);
  EXPECT_EQ(text_width("abc", 2), 3 * 12 - 2);
  EXPECT_GT(count_colour(img, {0, 0, 0}), 30);
}

TEST(Plot, BadInputsThrow) {
  PlotSeries s;
  s.x = {1, 2};
  s.y = {1};
  EXPECT_THROW(plot_lines({s}, PlotOptions{}), Error);
  PlotOptions tiny;
  tiny.width = 50;
  EXPECT_THROW(plot_lines({}, tiny), Error);
}

}  // namespace
}  // namespace pleno
