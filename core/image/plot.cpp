#include "core/image/plot.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <utility>

#include "core/util/error.h"

namespace pleno {

namespace {

// 5x7 glyphs, one byte per row (bit 4 = leftmost column).
struct Glyph {
  char c;
  uint8_t rows[7];
};
constexpr Glyph kFont[] = {
    {'0', {0x0E, 0x11, 0x13, 0x15, 0x19, 0x11, 0x0E}}, {'1', {0x04, 0x0C, 0x04, 0x04, 0x04, 0x04, 0x0E}},
    {'2', {0x0E, 0x11, 0x01, 0x02, 0x04, 0x08, 0x1F}}, {'3', {0x1F, 0x02, 0x04, 0x02, 0x01, 0x11, 0x0E}},
    {'4', {0x02, 0x06, 0x0A, 0x12, 0x1F, 0x02, 0x02}}, {'5', {0x1F, 0x10, 0x1E, 0x01, 0x01, 0x11, 0x0E}},
    {'6', {0x06, 0x08, 0x10, 0x1E, 0x11, 0x11, 0x0E}}, {'7', {0x1F, 0x01, 0x02, 0x04, 0x08, 0x08, 0x08}},
    {'8', {0x0E, 0x11, 0x11, 0x0E, 0x11, 0x11, 0x0E}}, {'9', {0x0E, 0x11, 0x11, 0x0F, 0x01, 0x02, 0x0C}},
    {'A', {0x0E, 0x11, 0x11, 0x1F, 0x11, 0x11, 0x11}}, {'B', {0x1E, 0x11, 0x11, 0x1E, 0x11, 0x11, 0x1E}},
    {'C', {0x0E, 0x11, 0x10, 0x10, 0x10, 0x11, 0x0E}}, {'D', {0x1C, 0x12, 0x11, 0x11, 0x11, 0x12, 0x1C}},
    {'E', {0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x1F}}, {'F', {0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x10}},
    {'G', {0x0E, 0x11, 0x10, 0x17, 0x11, 0x11, 0x0F}}, {'H', {0x11, 0x11, 0x11, 0x1F, 0x11, 0x11, 0x11}},
    {'I', {0x0E, 0x04, 0x04, 0x04, 0x04, 0x04, 0x0E}}, {'J', {0x07, 0x02, 0x02, 0x02, 0x02, 0x12, 0x0C}},
    {'K', {0x11, 0x12, 0x14, 0x18, 0x14, 0x12, 0x11}}, {'L', {0x10, 0x10, 0x10, 0x10, 0x10, 0x10, 0x1F}},
    {'M', {0x11, 0x1B, 0x15, 0x15, 0x11, 0x11, 0x11}}, {'N', {0x11, 0x11, 0x19, 0x15, 0x13, 0x11, 0x11}},
    {'O', {0x0E, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E}}, {'P', {0x1E, 0x11, 0x11, 0x1E, 0x10, 0x10, 0x10}},
    {'Q', {0x0E, 0x11, 0x11, 0x11, 0x15, 0x12, 0x0D}}, {'R', {0x1E, 0x11, 0x11, 0x1E, 0x14, 0x12, 0x11}},
    {'S', {0x0F, 0x10, 0x10, 0x0E, 0x01, 0x01, 0x1E}}, {'T', {0x1F, 0x04, 0x04, 0x04, 0x04, 0x04, 0x04}},
    {'U', {0x11, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E}}, {'V', {0x11, 0x11, 0x11, 0x11, 0x11, 0x0A, 0x04}},
    {'W', {0x11, 0x11, 0x11, 0x15, 0x15, 0x15, 0x0A}}, {'X', {0x11, 0x11, 0x0A, 0x04, 0x0A, 0x11, 0x11}},
    {'Y', {0x11, 0x11, 0x11, 0x0A, 0x04, 0x04, 0x04}}, {'Z', {0x1F, 0x01, 0x02, 0x04, 0x08, 0x10, 0x1F}},
    {' ', {0, 0, 0, 0, 0, 0, 0}},                      {'.', {0, 0, 0, 0, 0, 0x0C, 0x0C}},
    {',', {0, 0, 0, 0, 0x0C, 0x04, 0x08}},             {'-', {0, 0, 0, 0x1F, 0, 0, 0}},
    {'+', {0, 0x04, 0x04, 0x1F, 0x04, 0x04, 0}},       {':', {0, 0x0C, 0x0C, 0, 0x0C, 0x0C, 0}},
    {'/', {0, 0x01, 0x02, 0x04, 0x08, 0x10, 0}},       {'(', {0x02, 0x04, 0x08, 0x08, 0x08, 0x04, 0x02}},
    {')', {0x08, 0x04, 0x02, 0x02, 0x02, 0x04, 0x08}}, {'=', {0, 0, 0x1F, 0, 0x1F, 0, 0}},
    {'%', {0x18, 0x19, 0x02, 0x04, 0x08, 0x13, 0x03}}, {'_', {0, 0, 0, 0, 0, 0, 0x1F}},
    {'^', {0x04, 0x0A, 0x11, 0, 0, 0, 0}},             {'*', {0, 0x04, 0x15, 0x0E, 0x15, 0x04, 0}},
    {'<', {0x02, 0x04, 0x08, 0x10, 0x08, 0x04, 0x02}}, {'>', {0x08, 0x04, 0x02, 0x01, 0x02, 0x04, 0x08}},
    {'[', {0x0E, 0x08, 0x08, 0x08, 0x08, 0x08, 0x0E}}, {']', {0x0E, 0x02, 0x02, 0x02, 0x02, 0x02, 0x0E}},
    {'#', {0x0A, 0x0A, 0x1F, 0x0A, 0x1F, 0x0A, 0x0A}}, {'\'', {0x04, 0x04, 0x08, 0, 0, 0, 0}},
    {'|', {0x04, 0x04, 0x04, 0x04, 0x04, 0x04, 0x04}}, {'!', {0x04, 0x04, 0x04, 0x04, 0x04, 0, 0x04}},
    {'?', {0x0E, 0x11, 0x01, 0x02, 0x04, 0, 0x04}},
};
constexpr uint8_t kUnknownGlyph[7] = {0x1F, 0x11, 0x11, 0x11, 0x11, 0x11, 0x1F};

const uint8_t* glyph_rows(char c) {
  if (c >= 'a' && c <= 'z') c = char(c - 'a' + 'A');
  for (const Glyph& g : kFont)
    if (g.c == c) return g.rows;
  return kUnknownGlyph;
}

// A qualitative palette with enough contrast on white.
constexpr std::array<uint8_t, 3> kPalette[] = {{31, 119, 180}, {214, 39, 40},  {44, 160, 44},  {255, 127, 14},
                                               {148, 103, 189}, {140, 86, 75}, {227, 119, 194}, {127, 127, 127},
                                               {188, 189, 34},  {23, 190, 207}};

void put(ImageU8& img, int x, int y, std::array<uint8_t, 3> c) {
  if (x < 0 || y < 0 || x >= img.width || y >= img.height) return;
  uint8_t* p = img.pixel(x, y);
  p[0] = c[0];
  p[1] = c[1];
  p[2] = c[2];
}

void fill_rect(ImageU8& img, int x0, int y0, int x1, int y1, std::array<uint8_t, 3> c) {
  for (int y = std::max(0, y0); y < std::min(img.height, y1); ++y)
    for (int x = std::max(0, x0); x < std::min(img.width, x1); ++x) put(img, x, y, c);
}

// A thick segment stamped as squares every half pixel, clipped to [cx0, cx1) x [cy0, cy1).
void draw_segment(ImageU8& img, double x0, double y0, double x1, double y1, int width, std::array<uint8_t, 3> c,
                  int cx0, int cy0, int cx1, int cy1) {
  const double len = std::hypot(x1 - x0, y1 - y0);
  const int steps = std::max(1, int(std::ceil(len * 2)));
  const int r0 = -(width - 1) / 2, r1 = width / 2;
  for (int s = 0; s <= steps; ++s) {
    const double t = double(s) / steps;
    const int x = int(std::lround(x0 + t * (x1 - x0))), y = int(std::lround(y0 + t * (y1 - y0)));
    for (int dy = r0; dy <= r1; ++dy)
      for (int dx = r0; dx <= r1; ++dx) {
        const int px = x + dx, py = y + dy;
        if (px >= cx0 && px < cx1 && py >= cy0 && py < cy1) put(img, px, py, c);
      }
  }
}

std::string tick_label(double v, double step, bool log_axis) {
  char buf[32];
  if (v == 0) return "0";
  const double a = std::abs(v);
  if (log_axis || a >= 1e5 || a < 1e-3) {
    std::snprintf(buf, sizeof buf, "%.3g", v);
  } else {
    // Enough decimals to tell neighbouring ticks apart.
    const int decimals = std::clamp(int(std::ceil(-std::log10(step) - 1e-9)), 0, 6);
    std::snprintf(buf, sizeof buf, "%.*f", decimals, v);
  }
  return buf;
}

}  // namespace

int text_width(const std::string& text, int scale) { return int(text.size()) * 6 * scale - (text.empty() ? 0 : scale); }

int draw_text(ImageU8& img, int x, int y, const std::string& text, std::array<uint8_t, 3> rgb, int scale) {
  int cx = x;
  for (char ch : text) {
    const uint8_t* rows = glyph_rows(ch);
    for (int r = 0; r < 7; ++r)
      for (int col = 0; col < 5; ++col)
        if (rows[r] & (0x10 >> col)) fill_rect(img, cx + col * scale, y + r * scale, cx + (col + 1) * scale, y + (r + 1) * scale, rgb);
    cx += 6 * scale;
  }
  return cx - x;
}

std::vector<double> plot_ticks(double lo, double hi, bool log_axis, int target) {
  std::vector<double> t;
  if (!(hi > lo) || !std::isfinite(lo) || !std::isfinite(hi)) return t;
  if (log_axis) {
    if (!(lo > 0)) return t;
    const double d0 = std::floor(std::log10(lo) + 1e-9), d1 = std::ceil(std::log10(hi) - 1e-9);
    const bool fine = d1 - d0 <= 2;
    const int stride = std::max(1, int((d1 - d0) / std::max(1, target)));
    for (double d = d0; d <= d1; d += stride)
      for (double m : fine ? std::vector<double>{1, 2, 5} : std::vector<double>{1}) {
        const double v = m * std::pow(10.0, d);
        if (v >= lo * (1 - 1e-9) && v <= hi * (1 + 1e-9)) t.push_back(v);
      }
    return t;
  }
  const double raw = (hi - lo) / std::max(1, target);
  const double mag = std::pow(10.0, std::floor(std::log10(raw)));
  double step = mag;
  for (double m : {1.0, 2.0, 5.0, 10.0})
    if (m * mag >= raw * 0.999) {
      step = m * mag;
      break;
    }
  for (double v = std::ceil(lo / step - 1e-9) * step; v <= hi + step * 1e-9; v += step)
    t.push_back(std::abs(v) < step * 1e-9 ? 0.0 : v);
  return t;
}

ImageU8 plot_lines(const std::vector<PlotSeries>& series, const PlotOptions& o) {
  if (o.width < 120 || o.height < 80) throw Error("plot: expected an image of at least 120x80 pixels");
  for (const auto& s : series)
    if (s.x.size() != s.y.size()) throw Error("plot: series \"" + s.name + "\" has x and y of different lengths");
  const int scale = o.text_scale > 0 ? o.text_scale : std::max(1, std::min(o.width / 400, o.height / 250));
  const std::array<uint8_t, 3> black = {0, 0, 0}, grey = {225, 225, 225}, white = {255, 255, 255};
  ImageU8 img(o.width, o.height, 3, 255);

  // Data ranges in axis space (log10 on log axes).
  auto tx = [&](double v) { return o.log_x ? (v > 0 ? std::log10(v) : NAN) : v; };
  auto ty = [&](double v) { return o.log_y ? (v > 0 ? std::log10(v) : NAN) : v; };
  double xl = INFINITY, xh = -INFINITY, yl = INFINITY, yh = -INFINITY;
  for (const auto& s : series)
    for (size_t i = 0; i < s.x.size(); ++i) {
      const double a = tx(s.x[i]), b = ty(s.y[i]);
      if (!std::isfinite(a) || !std::isfinite(b)) continue;
      xl = std::min(xl, a), xh = std::max(xh, a), yl = std::min(yl, b), yh = std::max(yh, b);
    }
  if (!std::isfinite(xl)) xl = 0, xh = 1, yl = 0, yh = 1;
  auto pad = [](double& lo, double& hi, bool log_axis) {
    if (hi - lo < 1e-12 * std::max(1.0, std::abs(hi))) {
      lo -= log_axis ? 0.5 : std::max(0.5, std::abs(lo) * 0.1);
      hi += log_axis ? 0.5 : std::max(0.5, std::abs(hi) * 0.1);
    } else if (!log_axis) {
      const double m = 0.04 * (hi - lo);
      lo -= m;
      hi += m;
    }
  };
  pad(xl, xh, o.log_x);
  pad(yl, yh, o.log_y);
  if (std::isfinite(o.x_min)) xl = tx(o.x_min);
  if (std::isfinite(o.x_max)) xh = tx(o.x_max);
  if (std::isfinite(o.y_min)) yl = ty(o.y_min);
  if (std::isfinite(o.y_max)) yh = ty(o.y_max);
  if (!(xh > xl)) xh = xl + 1;
  if (!(yh > yl)) yh = yl + 1;

  // Ticks (data units) and the margins their labels need.
  auto to_data_x = [&](double a) { return o.log_x ? std::pow(10.0, a) : a; };
  auto to_data_y = [&](double a) { return o.log_y ? std::pow(10.0, a) : a; };
  const std::vector<double> xt = plot_ticks(to_data_x(xl), to_data_x(xh), o.log_x, std::max(2, o.width / 130));
  const std::vector<double> yt = plot_ticks(to_data_y(yl), to_data_y(yh), o.log_y, std::max(2, o.height / 80));
  const double xstep = xt.size() > 1 ? xt[1] - xt[0] : 1, ystep = yt.size() > 1 ? yt[1] - yt[0] : 1;
  int ylabel_w = 0;
  for (double v : yt) ylabel_w = std::max(ylabel_w, text_width(tick_label(v, ystep, o.log_y), scale));
  const int line_h = (kGlyphHeight + 4) * scale;
  const int left = 8 * scale + ylabel_w + 6 * scale;
  const int right = o.width - 10 * scale;
  const int top = (o.title.empty() ? 6 * scale : line_h + 6 * scale) + (o.y_label.empty() ? 0 : line_h);
  const int bottom = o.height - (line_h + 6 * scale) - (o.x_label.empty() ? 0 : line_h);
  if (right - left < 20 || bottom - top < 20) throw Error("plot: image too small for its labels");
  auto px = [&](double a) { return left + (a - xl) / (xh - xl) * (right - left); };
  auto py = [&](double b) { return bottom - (b - yl) / (yh - yl) * (bottom - top); };

  // Grid, ticks and labels.
  for (double v : xt) {
    const int x = int(std::lround(px(tx(v))));
    if (x < left || x > right) continue;
    fill_rect(img, x, top, x + 1, bottom, grey);
    fill_rect(img, x, bottom, x + 1, bottom + 3 * scale, black);
    const std::string s = tick_label(v, xstep, o.log_x);
    draw_text(img, x - text_width(s, scale) / 2, bottom + 5 * scale, s, black, scale);
  }
  for (double v : yt) {
    const int y = int(std::lround(py(ty(v))));
    if (y < top || y > bottom) continue;
    fill_rect(img, left, y, right, y + 1, grey);
    fill_rect(img, left - 3 * scale, y, left, y + 1, black);
    const std::string s = tick_label(v, ystep, o.log_y);
    draw_text(img, left - 5 * scale - text_width(s, scale), y - kGlyphHeight * scale / 2, s, black, scale);
  }
  // Axes box.
  fill_rect(img, left, top, right + 1, top + 1, black);
  fill_rect(img, left, bottom, right + 1, bottom + 1, black);
  fill_rect(img, left, top, left + 1, bottom + 1, black);
  fill_rect(img, right, top, right + 1, bottom + 1, black);
  if (!o.title.empty()) draw_text(img, (o.width - text_width(o.title, scale)) / 2, 4 * scale, o.title, black, scale);
  if (!o.y_label.empty()) draw_text(img, 4 * scale, top - line_h + 2 * scale, o.y_label, black, scale);
  if (!o.x_label.empty())
    draw_text(img, (left + right - text_width(o.x_label, scale)) / 2, o.height - line_h, o.x_label, black, scale);

  // Series, clipped to the plot area.
  int palette_i = 0;
  std::vector<std::array<uint8_t, 3>> colours;
  for (const auto& s : series) {
    const auto c = s.has_colour ? s.rgb : kPalette[palette_i++ % std::size(kPalette)];
    colours.push_back(c);
    bool have_prev = false;
    double qx = 0, qy = 0;
    for (size_t i = 0; i < s.x.size(); ++i) {
      const double a = tx(s.x[i]), b = ty(s.y[i]);
      if (!std::isfinite(a) || !std::isfinite(b)) {
        have_prev = false;
        continue;
      }
      const double x = px(a), y = py(b);
      if (have_prev) draw_segment(img, qx, qy, x, y, o.line_width, c, left + 1, top + 1, right, bottom);
      if (s.markers || s.x.size() == 1)
        draw_segment(img, x, y, x, y, o.line_width + 2 * scale, c, left + 1, top + 1, right, bottom);
      qx = x, qy = y, have_prev = true;
    }
  }

  // Legend in the corner of the plot area where it hides the fewest drawn series pixels (the
  // top-right one unless another hides fewer): a curve climbing into the top right stays visible.
  if (o.legend) {
    int w = 0, n = 0;
    for (const auto& s : series)
      if (!s.name.empty()) w = std::max(w, text_width(s.name, scale)), ++n;
    if (n > 0) {
      const int sw = 16 * scale, bw = w + sw + 12 * scale, bh = n * line_h + 6 * scale;
      auto hidden = [&](int x0, int y0) {
        int64_t count = 0;
        for (int y = std::max(0, y0); y < std::min(o.height, y0 + bh); ++y)
          for (int x = std::max(0, x0); x < std::min(o.width, x0 + bw); ++x) {
            const uint8_t* q = &img.data[(size_t(y) * size_t(o.width) + size_t(x)) * 3];
            const bool background = (q[0] == white[0] && q[1] == white[1] && q[2] == white[2]) ||
                                    (q[0] == grey[0] && q[1] == grey[1] && q[2] == grey[2]);
            count += !background;
          }
        return count;
      };
      const int x_right = right - bw - 6 * scale, x_left = left + 6 * scale;
      const int y_top = top + 6 * scale, y_bottom = bottom - bh - 6 * scale;
      int bx = x_right, by = y_top;
      int64_t best = hidden(bx, by);
      for (const auto& [cx, cy] : {std::pair<int, int>{x_left, y_top}, {x_right, y_bottom}, {x_left, y_bottom}}) {
        if (best == 0) break;
        const int64_t h = hidden(cx, cy);
        if (h < best) best = h, bx = cx, by = cy;
      }
      fill_rect(img, bx, by, bx + bw, by + bh, white);
      fill_rect(img, bx, by, bx + bw, by + 1, black);
      fill_rect(img, bx, by + bh - 1, bx + bw, by + bh, black);
      fill_rect(img, bx, by, bx + 1, by + bh, black);
      fill_rect(img, bx + bw - 1, by, bx + bw, by + bh, black);
      int k = 0;
      for (size_t i = 0; i < series.size(); ++i) {
        if (series[i].name.empty()) continue;
        const int y = by + 4 * scale + k * line_h;
        fill_rect(img, bx + 4 * scale, y + 3 * scale, bx + 4 * scale + sw - 4 * scale,
                  y + 3 * scale + std::max(2, o.line_width), colours[i]);
        draw_text(img, bx + 4 * scale + sw, y, series[i].name, black, scale);
        ++k;
      }
    }
  }
  return img;
}

}  // namespace pleno
