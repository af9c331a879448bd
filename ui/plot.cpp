#include "ui/plot.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

namespace pleno::ui {

double nice_step(double range, int count) {
  if (!(range > 0) || count < 1) return 1;
  const double raw = range / count;
  const double p = std::pow(10.0, std::floor(std::log10(raw)));
  const double m = raw / p;
  return p * (m < 1.5 ? 1 : m < 3.5 ? 2 : m < 7.5 ? 5 : 10);
}

namespace {
struct Range {
  float lo = std::numeric_limits<float>::infinity(), hi = -std::numeric_limits<float>::infinity();
  void add(float v) {
    if (!std::isfinite(v)) return;
    lo = std::min(lo, v);
    hi = std::max(hi, v);
  }
  bool valid() const { return lo <= hi; }
  void pad() {
    if (!valid()) {
      lo = 0;
      hi = 1;
    } else if (hi - lo < 1e-9f) {
      lo -= 0.5f;
      hi += 0.5f;
    }
  }
};
void format_value(char* buf, size_t n, double v) {
  const double a = std::abs(v);
  if (a != 0 && (a < 1e-3 || a >= 1e5)) std::snprintf(buf, n, "%.1e", v);
  else if (a < 1) std::snprintf(buf, n, "%.3g", v);
  else std::snprintf(buf, n, "%.4g", v);
}
}  // namespace

void draw_plot(const char* id, const std::vector<PlotSeries>& series, const PlotOptions& opt) {
  ImGui::PushID(id);
  ImDrawList* dl = ImGui::GetWindowDrawList();
  const ImVec2 origin = ImGui::GetCursorScreenPos();
  const float width = std::max(50.0f, ImGui::GetContentRegionAvail().x);
  const float legend_h = ImGui::GetTextLineHeight() + 2;
  const ImVec2 size(width, opt.height);
  ImGui::InvisibleButton("plot", size);
  const bool hovered = ImGui::IsItemHovered();
  const float left = 46, bottom = 18;
  const ImVec2 p0(origin.x + left, origin.y + legend_h), p1(origin.x + width - 6, origin.y + opt.height - bottom);
  dl->AddRectFilled(p0, p1, IM_COL32(20, 22, 27, 255));

  // Ranges: x over all series; y over non-normalised ones (normalised series use [0, 1]).
  Range xr, yr;
  std::vector<Range> own(series.size());
  bool any_plain = false;
  for (size_t s = 0; s < series.size(); ++s)
    for (size_t i = 0; i < series[s].x.size() && i < series[s].y.size(); ++i) {
      if (!std::isfinite(series[s].y[i])) continue;
      xr.add(series[s].x[i]);
      const float y = opt.log_y ? std::log10(std::max(1e-12f, series[s].y[i])) : series[s].y[i];
      own[s].add(y);
      if (!series[s].normalise) {
        yr.add(y);
        any_plain = true;
      }
    }
  if (!any_plain) {
    yr.lo = 0;
    yr.hi = 1;
  }
  if (opt.y_lo < opt.y_hi) {
    yr.lo = opt.y_lo;
    yr.hi = opt.y_hi;
  }
  xr.pad();
  yr.pad();
  if (opt.log_y) {
    // Whole decades, so a log axis always has labelled ticks.
    yr.lo = std::floor(yr.lo);
    yr.hi = std::max(yr.lo + 1.0f, std::ceil(yr.hi));
  }
  auto sx = [&](float x) { return p0.x + (x - xr.lo) / (xr.hi - xr.lo) * (p1.x - p0.x); };
  auto sy = [&](float y) { return p1.y - (y - yr.lo) / (yr.hi - yr.lo) * (p1.y - p0.y); };

  // Grid and tick labels.
  const ImU32 grid = IM_COL32(60, 64, 72, 255), text = IM_COL32(170, 175, 185, 255);
  char buf[32];
  {
    // Log axes tick whole decades (or the ends when the range is under one decade).
    const double step = opt.log_y ? std::max(1.0, std::round(nice_step(yr.hi - yr.lo, 4))) : nice_step(yr.hi - yr.lo, 4);
    for (double v = std::ceil(yr.lo / step) * step; v <= yr.hi + 1e-9; v += step) {
      const float y = sy(float(v));
      dl->AddLine(ImVec2(p0.x, y), ImVec2(p1.x, y), grid);
      format_value(buf, sizeof(buf), opt.log_y ? std::pow(10.0, v) : v);
      dl->AddText(ImVec2(origin.x + 2, y - 7), text, buf);
    }
    const double xs = nice_step(xr.hi - xr.lo, 5);
    for (double v = std::ceil(xr.lo / xs) * xs; v <= xr.hi + 1e-9; v += xs) {
      const float x = sx(float(v));
      dl->AddLine(ImVec2(x, p0.y), ImVec2(x, p1.y), grid);
      format_value(buf, sizeof(buf), v);
      dl->AddText(ImVec2(x - 8, p1.y + 2), text, buf);
    }
    if (!opt.x_label.empty()) {
      const ImVec2 ts = ImGui::CalcTextSize(opt.x_label.c_str());
      dl->AddText(ImVec2(p1.x - ts.x, origin.y), text, opt.x_label.c_str());
    }
  }
  for (const auto& [x, col] : opt.x_markers)
    if (std::isfinite(x) && x >= xr.lo && x <= xr.hi) dl->AddLine(ImVec2(sx(x), p0.y), ImVec2(sx(x), p1.y), col, 1.5f);

  // Series, downsampled to about one point per pixel column.
  dl->PushClipRect(p0, p1, true);
  for (size_t s = 0; s < series.size(); ++s) {
    const PlotSeries& ser = series[s];
    const size_t n = std::min(ser.x.size(), ser.y.size());
    const size_t stride = std::max<size_t>(1, n / size_t(std::max(1.0f, p1.x - p0.x)));
    Range r = own[s];
    r.pad();
    auto ymap = [&](float y) {
      float v = opt.log_y ? std::log10(std::max(1e-12f, y)) : y;
      if (ser.normalise) v = yr.lo + (v - r.lo) / (r.hi - r.lo) * (yr.hi - yr.lo);
      return sy(v);
    };
    std::vector<ImVec2> pts;
    auto flush = [&] {
      if (pts.size() >= 2) dl->AddPolyline(pts.data(), int(pts.size()), ser.color, 0, 1.6f);
      pts.clear();
    };
    for (size_t i = 0; i < n; i += stride) {
      if (!std::isfinite(ser.y[i])) {
        if (!ser.markers) flush();
        continue;
      }
      const ImVec2 p(sx(ser.x[i]), ymap(ser.y[i]));
      pts.push_back(p);
      if (ser.markers) dl->AddCircleFilled(p, 2.5f, ser.color);
    }
    if (n > 0 && (n - 1) % stride != 0 && std::isfinite(ser.y[n - 1])) pts.push_back(ImVec2(sx(ser.x[n - 1]), ymap(ser.y[n - 1])));
    flush();
  }
  dl->PopClipRect();

  // Legend above the plot.
  float lx = p0.x;
  for (size_t s = 0; s < series.size(); ++s) {
    std::string label = series[s].label;
    if (series[s].normalise && own[s].valid()) {
      format_value(buf, sizeof(buf), opt.log_y ? std::pow(10.0, own[s].hi) : own[s].hi);
      label += std::string(" (max ") + buf + ")";
    }
    dl->AddRectFilled(ImVec2(lx, origin.y + 4), ImVec2(lx + 10, origin.y + 12), series[s].color);
    dl->AddText(ImVec2(lx + 14, origin.y), text, label.c_str());
    lx += 24 + ImGui::CalcTextSize(label.c_str()).x;
  }

  if (hovered && xr.valid()) {
    const float mx = ImGui::GetIO().MousePos.x;
    const float xv = xr.lo + (mx - p0.x) / (p1.x - p0.x) * (xr.hi - xr.lo);
    dl->AddLine(ImVec2(mx, p0.y), ImVec2(mx, p1.y), IM_COL32(255, 255, 255, 90));
    ImGui::BeginTooltip();
    format_value(buf, sizeof(buf), xv);
    ImGui::Text("%s %s", opt.x_label.c_str(), buf);
    for (const PlotSeries& ser : series) {
      // Nearest finite sample in x.
      float best = std::numeric_limits<float>::infinity(), val = NAN;
      for (size_t i = 0; i < ser.x.size() && i < ser.y.size(); ++i)
        if (std::isfinite(ser.y[i]) && std::abs(ser.x[i] - xv) < best) {
          best = std::abs(ser.x[i] - xv);
          val = ser.y[i];
        }
      if (std::isfinite(val)) {
        format_value(buf, sizeof(buf), val);
        ImGui::TextColored(ImGui::ColorConvertU32ToFloat4(ser.color), "%s: %s", ser.label.c_str(), buf);
      }
    }
    ImGui::EndTooltip();
  }
  ImGui::PopID();
}

}  // namespace pleno::ui
