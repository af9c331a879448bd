#include "core/study/quadrature_study.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <memory>
#include <sstream>

#include "core/study/analytic_fields.h"
#include "core/image/image.h"
#include "core/image/image_io.h"
#include "core/util/log.h"
#include "core/image/plot.h"
#include "core/camera/rays.h"
#include "core/render/occupancy_grid.h"
#include "core/render/sampler.h"
#include "core/util/thread_pool.h"

namespace pleno {

namespace {

using Clock = std::chrono::steady_clock;

// Study rays: origins on a sphere of radius 4 about the origin (outside every study box), aimed
// at uniform points of the field's interest box.
RayBatch study_rays(const AnalyticField& f, int64_t n, uint64_t seed) {
  RayBatch rays;
  rays.resize(n);
  const Eigen::AlignedBox3f aim = f.interest();
  for (int64_t i = 0; i < n; ++i) {
    const float z = 2.0f * hash_uniform(seed, uint64_t(i), 0) - 1.0f;
    const float phi = 2.0f * float(M_PI) * hash_uniform(seed, uint64_t(i), 1);
    const float rxy = std::sqrt(std::max(0.0f, 1.0f - z * z));
    const Eigen::Vector3f o = 4.0f * Eigen::Vector3f(rxy * std::cos(phi), rxy * std::sin(phi), z);
    Eigen::Vector3f target;
    for (int a = 0; a < 3; ++a)
      target[a] = aim.min()[a] + hash_uniform(seed, uint64_t(i), 2 + a) * (aim.max()[a] - aim.min()[a]);
    rays.set(i, Ray{o, (target - o).normalized()});
  }
  return rays;
}

// Density and colour at every sample position, in parallel.
void evaluate_field(const AnalyticField& f, const SampleBuffer& s, const RayBatch& rays, std::vector<float>* sigma,
                    std::vector<float>* rgb) {
  const int64_t n = s.n_samples();
  sigma->resize(size_t(n));
  rgb->resize(size_t(n) * 3);
  ThreadPool::global().parallel_for(
      s.n_rays(),
      [&](int64_t rb, int64_t re, int) {
        for (int64_t r = rb; r < re; ++r) {
          const Eigen::Vector3f o = rays.origin(r), d = rays.direction(r);
          for (int64_t i = s.offsets[size_t(r)]; i < s.offsets[size_t(r) + 1]; ++i) {
            const Eigen::Vector3f p = o + s.t[size_t(i)] * d;
            (*sigma)[size_t(i)] = f.density(p);
            const Eigen::Vector3f c = f.colour(p);
            for (int k = 0; k < 3; ++k) (*rgb)[size_t(i) * 3 + k] = c[k];
          }
        }
      },
      16);
}

// Occupancy grids over the field's bounds (res^3 cells), for the trainer's marcher
// (OccupancyGrid::march). `occupied(lo, size)` decides a cell from its corner and size.
template <class CellTest>
OccupancyGrid study_grid(const AnalyticField& f, int res, CellTest&& occupied) {
  const Eigen::AlignedBox3f box = f.bounds();
  const Eigen::Vector3f cell = box.sizes() / float(res);
  std::vector<float> values(size_t(res) * res * res, 0.0f);
  ThreadPool::global().parallel_for(
      int64_t(res) * res * res,
      [&](int64_t b, int64_t e, int) {
        for (int64_t c = b; c < e; ++c) {
          const int x = int(c % res), y = int((c / res) % res), z = int(c / (int64_t(res) * res));
          const Eigen::Vector3f lo = box.min() + cell.cwiseProduct(Eigen::Vector3f(float(x), float(y), float(z)));
          values[size_t(c)] = occupied(lo, cell) ? 1.0f : 0.0f;
        }
      },
      64);
  // Values 1 (occupied) and 0: any threshold the grid derives from their mean lies between.
  OccupancyGrid grid(res);
  grid.set_state(std::move(values), 1);
  return grid;
}

// From density samples only: per_axis^3 points per cell, occupied when any exceeds threshold,
// then dilated by `dilate` cells (a sampled cell test misses features between its sample points:
// cube edges, thin shells, Gaussian tails below the threshold; the neighbours catch them).
OccupancyGrid sampled_grid(const AnalyticField& f, int res, int per_axis, float threshold, int dilate) {
  const OccupancyGrid sampled = study_grid(f, res, [&](const Eigen::Vector3f& lo, const Eigen::Vector3f& size) {
    for (int k = 0; k < per_axis * per_axis * per_axis; ++k) {
      const Eigen::Vector3f u((k % per_axis + 0.5f) / per_axis, ((k / per_axis) % per_axis + 0.5f) / per_axis,
                              (k / (per_axis * per_axis) + 0.5f) / per_axis);
      if (f.density(lo + size.cwiseProduct(u)) > threshold) return true;
    }
    return false;
  });
  if (dilate <= 0) return sampled;
  const Eigen::Vector3f origin = f.bounds().min(), cell = f.bounds().sizes() / float(res);
  return study_grid(f, res, [&](const Eigen::Vector3f& lo, const Eigen::Vector3f&) {
    const Eigen::Vector3f u = (lo - origin).cwiseQuotient(cell);
    const int x = int(std::lround(u.x())), y = int(std::lround(u.y())), z = int(std::lround(u.z()));
    for (int dz = -dilate; dz <= dilate; ++dz)
      for (int dy = -dilate; dy <= dilate; ++dy)
        for (int dx = -dilate; dx <= dilate; ++dx) {
          const int X = x + dx, Y = y + dy, Z = z + dz;
          if (X >= 0 && Y >= 0 && Z >= 0 && X < res && Y < res && Z < res && sampled.occupied_cell(X, Y, Z))
            return true;
        }
    return false;
  });
}

// From the exact support: the best any grid of this resolution can do.
OccupancyGrid exact_grid(const AnalyticField& f, int res) {
  return study_grid(f, res, [&](const Eigen::Vector3f& lo, const Eigen::Vector3f& size) {
    return f.occupies(Eigen::AlignedBox3f(lo, lo + size));
  });
}

// The rays marched through `grid` (over the field's bounds) with the trainer's marcher at a fixed
// world step, from each ray's box entry, segments evaluated at their midpoints.
SampleBuffer march_study(const OccupancyGrid& grid, const AnalyticField& f, const RayBatch& rays,
                         const std::vector<RayInterval>& iv, float step, int max_samples) {
  const Eigen::Vector3f lo = f.bounds().min(), inv = f.bounds().sizes().cwiseInverse();
  return pack_marches(rays.size(), max_samples, [&](int64_t r, float* t_out) {
    const RayInterval& v = iv[size_t(r)];
    if (v.empty() || !std::isfinite(v.t_far)) return 0;
    const Eigen::Vector3f o = (rays.origin(r) - lo).cwiseProduct(inv), d = rays.direction(r).cwiseProduct(inv);
    return grid.march(o.data(), d.data(), v.t_near, v.t_far, step, 0.0f, max_samples, t_out);
  });
}

struct RunResult {
  CompositeResult out;
  double evaluations = 0;  // field evaluations, all passes
};

struct Exact {
  std::vector<double> rgb, opacity;  // [n, 3], [n]
};

void score(const RunResult& run, const Exact& ex, QuadratureRow* row) {
  const size_t n = ex.opacity.size();
  double ce = 0, cm = 0, oe = 0, om = 0, comp = 0;
  for (size_t i = 0; i < n; ++i) {
    for (int c = 0; c < 3; ++c) {
      const double e = std::abs(double(run.out.rgb[3 * i + c]) - ex.rgb[3 * i + c]);
      ce += e;
      cm = std::max(cm, e);
    }
    const double e = std::abs(double(run.out.opacity[i]) - ex.opacity[i]);
    oe += e;
    om = std::max(om, e);
    comp += run.out.n_composited[i];
  }
  row->colour_mae = ce / double(3 * n);
  row->colour_max = cm;
  row->opacity_mae = oe / double(n);
  row->opacity_max = om;
  row->composited_per_ray = comp / double(n);
  row->samples_per_ray = run.evaluations / double(n);
}

}  // namespace

std::vector<QuadratureRow> run_quadrature_study(const QuadratureStudyOptions& opt) {
  std::vector<QuadratureRow> rows;
  CompositeOptions comp;
  comp.t_stop = opt.t_stop;
  comp.background = Eigen::Vector3f(0.2f, 0.3f, 0.4f);
  const Eigen::Vector3d bg = comp.background.cast<double>();

  for (const auto& field : quadrature_study_fields()) {
    if (!opt.fields.empty() && std::find(opt.fields.begin(), opt.fields.end(), field->name()) == opt.fields.end())
      continue;
    const AnalyticField& f = *field;
    const RayBatch rays = study_rays(f, opt.n_rays, opt.seed);
    const std::vector<RayInterval> iv = intersect_aabb(rays, f.bounds());
    Exact ex;
    ex.rgb.resize(size_t(opt.n_rays) * 3);
    ex.opacity.resize(size_t(opt.n_rays));
    for (int64_t i = 0; i < opt.n_rays; ++i) {
      Eigen::Vector3d c(bg);
      double o = 0;
      const RayInterval r = iv[size_t(i)];
      if (!r.empty())
        f.exact(rays.origin(i).cast<double>(), rays.direction(i).cast<double>(), r.t_near, r.t_far, bg, &c, &o);
      for (int k = 0; k < 3; ++k) ex.rgb[size_t(i) * 3 + k] = c[k];
      ex.opacity[size_t(i)] = o;
    }

    const auto t_grid = Clock::now();
    const OccupancyGrid grid =
        sampled_grid(f, opt.grid_resolution, opt.grid_samples_per_axis, opt.grid_threshold, opt.grid_dilate);
    const double grid_seconds = std::chrono::duration<double>(Clock::now() - t_grid).count();
    const OccupancyGrid exact = exact_grid(f, opt.exact_resolution);
    log_info(strprintf("study quadrature: %s: sampled grid %d^3 %.3f%% occupied (built in %.3f s), exact grid %d^3 "
                       "%.3f%%",
                       f.name().c_str(), opt.grid_resolution, 100.0 * grid.occupied_fraction(), grid_seconds,
                       opt.exact_resolution, 100.0 * exact.occupied_fraction()));

    // Times `run` (repeated up to min_seconds), scores the last result, appends a row.
    auto measure = [&](const std::string& method, int setting, double setup, auto&& run) {
      RunResult res;
      double total = 0;
      int reps = 0;
      do {
        const auto t0 = Clock::now();
        res = run();
        total += std::chrono::duration<double>(Clock::now() - t0).count();
        ++reps;
      } while (total < opt.min_seconds && reps < 50);
      QuadratureRow row;
      row.field = f.name();
      row.method = method;
      row.setting = setting;
      row.seconds_per_mray = total / reps / double(opt.n_rays) * 1e6;
      row.setup_seconds = setup;
      score(res, ex, &row);
      rows.push_back(row);
    };

    auto render = [&](const SampleBuffer& s, bool weights) {
      std::vector<float> sigma, rgb;
      evaluate_field(f, s, rays, &sigma, &rgb);
      return composite(s.view(), sigma.data(), rgb.data(), comp, weights);
    };

    for (int n = 8; n <= 4096; n *= 2)
      measure("uniform", n, 0.0, [&] {
        SampleBuffer s = sample_stratified(iv, StratifiedOptions{n, false, 0});
        return RunResult{render(s, false), double(s.n_samples())};
      });
    for (int n = 8; n <= 512; n *= 2)
      measure("hierarchical", n, 0.0, [&] {
        SampleBuffer coarse = sample_stratified(iv, StratifiedOptions{n, false, 0});
        CompositeResult c = render(coarse, true);
        ImportanceOptions io;
        io.n_samples = 2 * n;
        SampleBuffer fine = sample_importance(coarse.view(), c.weights.data(), io);
        return RunResult{render(fine, false), double(coarse.n_samples() + fine.n_samples())};
      });
    const float diag = f.bounds().diagonal().norm();
    for (int n = 64; n <= 8192; n *= 4) {
      const float step = diag / float(n);
      const int max_samples = 2 * n + 2;  // a ray crosses at most a diagonal of steps
      measure("march_exact", n, 0.0, [&] {
        SampleBuffer s = march_study(exact, f, rays, iv, step, max_samples);
        return RunResult{render(s, false), double(s.n_samples())};
      });
      measure("march_grid", n, grid_seconds, [&] {
        SampleBuffer s = march_study(grid, f, rays, iv, step, max_samples);
        return RunResult{render(s, false), double(s.n_samples())};
      });
    }
  }
  return rows;
}

std::string quadrature_markdown(const std::vector<QuadratureRow>& rows) {
  std::ostringstream o;
  o << "| field | method | N | samples/ray | composited/ray | colour MAE | colour max | opacity MAE | opacity max | s "
       "/ Mray |\n";
  o << "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |\n";
  for (const auto& r : rows)
    o << strprintf("| %s | %s | %d | %.1f | %.1f | %.2e | %.2e | %.2e | %.2e | %.3f |\n", r.field.c_str(),
                   r.method.c_str(), r.setting, r.samples_per_ray, r.composited_per_ray, r.colour_mae, r.colour_max,
                   r.opacity_mae, r.opacity_max, r.seconds_per_mray);
  return o.str();
}

std::string quadrature_csv(const std::vector<QuadratureRow>& rows) {
  std::ostringstream o;
  o << "field,method,n,samples_per_ray,composited_per_ray,colour_mae,colour_max,opacity_mae,opacity_max,seconds_per_"
       "mray,"
       "setup_seconds\n";
  for (const auto& r : rows)
    o << strprintf("%s,%s,%d,%.6g,%.6g,%.6e,%.6e,%.6e,%.6e,%.6g,%.6g\n", r.field.c_str(), r.method.c_str(), r.setting,
                   r.samples_per_ray, r.composited_per_ray, r.colour_mae, r.colour_max, r.opacity_mae, r.opacity_max,
                   r.seconds_per_mray, r.setup_seconds);
  return o.str();
}

nlohmann::json quadrature_json(const std::vector<QuadratureRow>& rows) {
  nlohmann::json a = nlohmann::json::array();
  for (const auto& r : rows)
    a.push_back({{"field", r.field},
                 {"method", r.method},
                 {"n", r.setting},
                 {"samples_per_ray", r.samples_per_ray},
                 {"composited_per_ray", r.composited_per_ray},
                 {"colour_mae", r.colour_mae},
                 {"colour_max", r.colour_max},
                 {"opacity_mae", r.opacity_mae},
                 {"opacity_max", r.opacity_max},
                 {"seconds_per_mray", r.seconds_per_mray},
                 {"setup_seconds", r.setup_seconds}});
  return {{"study", "quadrature"}, {"rows", a}};
}

// ---- plot: one core/image/plot.h log-log chart per field, tiled 2 x 2 ----
void write_quadrature_plot(const std::string& path, const std::vector<QuadratureRow>& rows) {
  std::vector<std::string> fields, methods;
  for (const auto& r : rows) {
    if (std::find(fields.begin(), fields.end(), r.field) == fields.end()) fields.push_back(r.field);
    if (std::find(methods.begin(), methods.end(), r.method) == methods.end()) methods.push_back(r.method);
  }
  const int pw = 640, ph = 460, cols = 2;
  const int n_rows = std::max(1, int((fields.size() + cols - 1) / cols));
  ImageU8 out(pw * cols, ph * n_rows, 3, 255);
  for (size_t fi = 0; fi < fields.size(); ++fi) {
    std::vector<PlotSeries> series;
    for (const auto& m : methods) {
      PlotSeries s;
      s.name = m;
      s.markers = true;
      for (const auto& r : rows)
        if (r.field == fields[fi] && r.method == m) {
          s.x.push_back(r.seconds_per_mray);
          s.y.push_back(std::max(r.colour_mae, 1e-9));  // log axis: an exact 0 sits at the floor
        }
      series.push_back(std::move(s));
    }
    PlotOptions po;
    po.width = pw;
    po.height = ph;
    po.title = fields[fi] + ": colour error vs cost";
    po.x_label = "seconds per million rays";
    po.y_label = "colour MAE";
    po.log_x = po.log_y = true;
    const ImageU8 panel = plot_lines(series, po);
    const int ox = int(fi % cols) * pw, oy = int(fi / cols) * ph;
    for (int y = 0; y < panel.height; ++y)
      for (int x = 0; x < panel.width; ++x)
        for (int c = 0; c < 3; ++c) out.at(ox + x, oy + y, c) = panel.at(x, y, c);
  }
  write_png(path, out);
}

}  // namespace pleno
