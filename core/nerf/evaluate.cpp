#include "core/nerf/evaluate.h"

#include <algorithm>
#include <chrono>
#include <cmath>

#include "core/image/image_io.h"
#include "core/image/metrics.h"
#include "core/util/file_util.h"

namespace pleno {

ImageF ground_truth_rgb(const View& view, const Eigen::Vector3f& bg) {
  ImageF out(view.width(), view.height(), 3);
  const bool has_alpha = view.channels() == 4;
  for (int y = 0; y < view.height(); ++y)
    for (int x = 0; x < view.width(); ++x) {
      const float a = has_alpha ? view.value(x, y, 3) : 1.0f;
      for (int c = 0; c < 3; ++c) out.at(x, y, c) = view.value(x, y, c) * a + bg[c] * (1.0f - a);
    }
  return out;
}

EvalResult evaluate(const NerfModel& model, const Dataset& data, const std::vector<View>& views,
                    const EvalOptions& opts) {
  RenderOptions ro;
  ro.background = data.background;
  return evaluate_views(data, views, opts, [&](const View& v) {
    RenderedImage r = model.render(v.intrinsics, v.c2w, ro);
    EvalRender out;
    for (float k : r.samples) out.samples += k;
    out.rays = double(r.samples.size()) * model.render_pixel_rays();  // samples are summed over a pixel's rays
    out.rgb = std::move(r.rgb);
    return out;
  });
}

std::vector<size_t> spread_selection(size_t count, size_t n) {
  if (n == 0 || n > count) n = count;
  std::vector<size_t> out(n);
  for (size_t i = 0; i < n; ++i) out[i] = size_t(uint64_t(i) * uint64_t(count) / uint64_t(n));
  return out;
}

EvalResult evaluate_views(const Dataset& data, const std::vector<View>& views, const EvalOptions& opts,
                          const std::function<EvalRender(const View&)>& render) {
  EvalResult result;
  const std::vector<size_t> which = spread_selection(views.size(), size_t(std::max(0, opts.max_views)));
  const size_t n = which.size();
  double samples = 0, rays = 0;
  const auto t_start = std::chrono::steady_clock::now();
  for (size_t i = 0; i < n; ++i) {
    const View& v = views[which[i]];
    const auto t0 = std::chrono::steady_clock::now();
    const EvalRender r = render(v);
    const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const ImageF gt = ground_truth_rgb(v, data.background);
    ViewScore s;
    s.name = v.name;
    s.psnr = std::min(100.0, image_psnr(r.rgb, gt));
    s.ssim = image_ssim(r.rgb, gt);
    s.render_seconds = secs;
    samples += r.samples;
    rays += r.rays;
    result.views.push_back(s);
    if (!opts.image_dir.empty()) {
      std::string stem = v.name;
      std::replace(stem.begin(), stem.end(), '/', '_');
      ensure_parent_dir(opts.image_dir + "/" + stem + ".png");
      write_image(opts.image_dir + "/" + stem + ".png", r.rgb);
      ImageF err(gt.width, gt.height, 3);
      for (size_t k = 0; k < err.data.size(); ++k) err.data[k] = std::min(1.0f, 4.0f * std::abs(r.rgb.data[k] - gt.data[k]));
      write_image(opts.image_dir + "/" + stem + "_error.png", err);
    }
    if (opts.progress)
      opts.progress(i + 1, n, std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count());
  }
  for (const auto& s : result.views) {
    result.mean_psnr += s.psnr;
    result.mean_ssim += s.ssim;
    result.mean_render_seconds += s.render_seconds;
  }
  if (!result.views.empty()) {
    result.mean_psnr /= double(result.views.size());
    result.mean_ssim /= double(result.views.size());
    result.mean_render_seconds /= double(result.views.size());
  }
  result.mean_samples_per_ray = rays > 0 ? samples / rays : 0;
  return result;
}

}  // namespace pleno
