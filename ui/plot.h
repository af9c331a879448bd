#pragma once
// Line plots drawn with ImGui's draw list (Debian has no implot). Series share the x axis; each
// may be normalised to its own range (shown in the legend) so quantities of different units fit
// one plot. NaN y values are gaps (test PSNR exists only at evaluation points).
#include <imgui.h>

#include <string>
#include <vector>

namespace pleno::ui {

struct PlotSeries {
  std::string label;
  std::vector<float> x, y;
  ImU32 color = IM_COL32(255, 255, 255, 255);
  bool normalise = false;  // scale to [0, 1] of its own min/max
  bool markers = false;    // draw a dot at every point (sparse series)
};

struct PlotOptions {
  float height = 140;  // pixels
  bool log_y = false;
  std::string x_label;
  std::string y_label;
  // Fixed y range when lo < hi, else automatic.
  float y_lo = 0, y_hi = 0;
  std::vector<std::pair<float, ImU32>> x_markers;  // vertical lines
};

// Draws in the current window at the cursor, full content width. Shows the values under the
// mouse as a tooltip.
void draw_plot(const char* id, const std::vector<PlotSeries>& series, const PlotOptions& options);

// "Nice" tick step for a range (1, 2 or 5 times a power of ten, about `count` ticks).
double nice_step(double range, int count);

}  // namespace pleno::ui
