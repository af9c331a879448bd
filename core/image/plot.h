#pragma once
// Line charts rasterised into an RGB ImageU8 with no external dependency: axes, "nice" ticks
// with numeric labels, optional log axes, a legend and several coloured series. Text uses a
// built-in 5x7 bitmap font (digits, A-Z, common punctuation; lower case is drawn as upper case,
// other characters as a hollow box). Used by fit-image, study and bench for error-vs-time plots.
#include <array>
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "core/image/image.h"

namespace pleno {

struct PlotSeries {
  std::string name;           // legend entry (empty: not listed)
  std::vector<double> x, y;   // same length; non-finite points (or <= 0 on a log axis) break the line
  std::array<uint8_t, 3> rgb = {0, 0, 0};
  bool has_colour = false;    // false: the next colour of the built-in palette
  bool markers = false;       // also draw a small square at every point
};

struct PlotOptions {
  int width = 800, height = 500;  // pixels of the whole image
  std::string title, x_label, y_label;
  bool log_x = false, log_y = false;
  // Axis ranges; NaN = from the data (with a small margin on linear axes).
  double x_min = NAN, x_max = NAN, y_min = NAN, y_max = NAN;
  int line_width = 2;  // pixels
  int text_scale = 0;  // font pixel size multiplier; 0 = from the image size
  bool legend = true;
};

// Throws pleno::Error for a size below 120x80 or series whose x and y lengths differ.
ImageU8 plot_lines(const std::vector<PlotSeries>& series, const PlotOptions& options);

// Tick positions for [lo, hi] (in data units): about `target` ticks at 1/2/5 x 10^k steps on a
// linear axis, at powers of ten (plus 2x and 5x when the range is under two decades) on a log axis.
std::vector<double> plot_ticks(double lo, double hi, bool log_axis, int target = 6);

// Text drawing into any RGB image (also for callers that annotate images): top-left at (x, y),
// glyphs 6 * scale pixels apart. Returns the width drawn in pixels.
int draw_text(ImageU8& img, int x, int y, const std::string& text, std::array<uint8_t, 3> rgb, int scale = 1);
int text_width(const std::string& text, int scale = 1);
constexpr int kGlyphHeight = 7;  // font rows, times scale

}  // namespace pleno
