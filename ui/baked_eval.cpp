#include "ui/baked_eval.h"

#include <algorithm>
#include <chrono>
#include <cmath>

#include "core/export/baked_scene.h"
#include "core/image/image_io.h"
#include "core/image/metrics.h"
#include "core/util/error.h"
#include "core/util/file_util.h"
#include "ui/baked_renderer.h"

namespace pleno::ui {

EvalResult evaluate_baked(const std::string& glb_path, const Dataset& data, const std::vector<View>& views,
                          const EvalOptions& opts) {
  const BakedScene scene = read_baked_glb(glb_path);
  HiddenGlContext context;
  BakedRenderer renderer;
  renderer.upload(scene);
  OffscreenTarget target;
  EvalResult result;
  const size_t n = opts.max_views > 0 ? std::min(views.size(), size_t(opts.max_views)) : views.size();
  const auto t_start = std::chrono::steady_clock::now();
  for (size_t i = 0; i < n; ++i) {
    const View& v = views[i];
    if (v.intrinsics.model != CameraModel::kPinhole)
      throw_error(v.name, "camera model", "the baked renderer draws pinhole cameras only");
    const auto t0 = std::chrono::steady_clock::now();
    const ImageF img = render_baked(renderer, target, v.c2w, v.intrinsics, data.background);
    const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const ImageF gt = ground_truth_rgb(v, data.background);
    ViewScore s;
    s.name = v.name;
    s.psnr = std::min(100.0, image_psnr(img, gt));
    s.ssim = image_ssim(img, gt);
    s.render_seconds = secs;
    result.views.push_back(s);
    if (!opts.image_dir.empty()) {
      std::string stem = v.name;
      std::replace(stem.begin(), stem.end(), '/', '_');
      ensure_parent_dir(opts.image_dir + "/" + stem + ".png");
      write_image(opts.image_dir + "/" + stem + ".png", img);
      ImageF err(gt.width, gt.height, 3);
      for (size_t k = 0; k < err.data.size(); ++k) err.data[k] = std::min(1.0f, 4.0f * std::abs(img.data[k] - gt.data[k]));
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
  return result;
}

}  // namespace pleno::ui
