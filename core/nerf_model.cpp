#include "core/nerf_model.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "core/error.h"
#include "core/rays.h"
#include "core/thread_pool.h"
#include "core/volume_renderer.h"

namespace pleno {

NerfModel::NerfModel(const nlohmann::json& field_config, const Eigen::AlignedBox3d& aabb, int occupancy_resolution)
    : m_field(make_field(field_config)), m_aabb(aabb), m_grid(occupancy_resolution) {
  if (aabb.isEmpty() || !(aabb.sizes().minCoeff() > 0)) throw Error(error_text("", "aabb", "expected a non-empty scene box"));
  m_box = aabb.cast<float>();
  m_min = aabb.min().cast<float>();
  m_inv_size = aabb.sizes().cast<float>().cwiseInverse();
  m_step = float(std::sqrt(3.0) / 1024.0 * aabb.sizes().maxCoeff());
  m_params.assign(m_field->n_params(), 0.0f);
  m_field->init_params(m_params.data(), 1);
}

NerfModel::NerfModel(const NerfModel& o)
    : m_field(make_field(o.m_field->config())),
      m_aabb(o.m_aabb),
      m_box(o.m_box),
      m_min(o.m_min),
      m_inv_size(o.m_inv_size),
      m_step(o.m_step),
      m_params(o.m_params),
      m_grid(o.m_grid) {}

Eigen::Vector3f NerfModel::to_unit(const Eigen::Vector3f& p) const { return (p - m_min).cwiseProduct(m_inv_size); }

int NerfModel::march(const Eigen::Vector3f& origin, const Eigen::Vector3f& dir, float near, float jitter,
                     int max_samples, float* t_out) const {
  const RayInterval hit = intersect_aabb(origin, dir, m_box, near);
  if (hit.empty()) return 0;
  // The grid marches in box units per world t.
  const Eigen::Vector3f o = to_unit(origin);
  const Eigen::Vector3f d = dir.cwiseProduct(m_inv_size);
  const float t0 = hit.t_near, t1 = hit.t_far;
  return m_grid.march(o.data(), d.data(), t0, t1, m_step, jitter, max_samples, t_out);
}

void NerfModel::density_world(const float* pos_world, int64_t n, float* sigma) const {
  std::vector<float> unit(static_cast<size_t>(n) * 3);
  for (int64_t i = 0; i < n; ++i)
    for (int a = 0; a < 3; ++a) unit[i * 3 + a] = (pos_world[i * 3 + a] - m_min[a]) * m_inv_size[a];
  m_field->density(unit.data(), n, m_params.data(), sigma);
}

void NerfModel::update_grid(uint64_t seed, float decay, float fraction) {
  m_grid.update([&](const float* pos, int64_t n, float* sigma) { m_field->density(pos, n, m_params.data(), sigma); },
                m_step, seed, decay, fraction);
}

RenderedImage NerfModel::render(const Intrinsics& intr, const Pose& c2w, const RenderOptions& opts) const {
  const int w = intr.width, h = intr.height;
  RenderedImage out;
  out.rgb = ImageF(w, h, 3);
  out.opacity.assign(size_t(w) * h, 0.0f);
  out.depth.assign(size_t(w) * h, std::numeric_limits<float>::infinity());
  out.samples.assign(size_t(w) * h, 0.0f);
  const int64_t n_pixels = int64_t(w) * h;
  const int max_s = opts.max_samples_per_ray;
  std::vector<float> t_buf;
  std::vector<int> counts;
  std::vector<float> pos, dirs, sigma, rgb, t0s, t1s;
  std::vector<int32_t> n_used;
  for (int64_t begin = 0; begin < n_pixels; begin += opts.rays_per_batch) {
    const int64_t nr = std::min<int64_t>(opts.rays_per_batch, n_pixels - begin);
    // March every ray of the batch (parallel), then evaluate all their samples at once.
    t_buf.resize(size_t(nr) * max_s * 2);
    counts.assign(size_t(nr), 0);
    std::vector<Eigen::Vector3f> origins(static_cast<size_t>(nr)), ray_dirs(static_cast<size_t>(nr));
    ThreadPool::global().parallel_for(nr, [&](int64_t b, int64_t e, int) {
      for (int64_t r = b; r < e; ++r) {
        const int64_t p = begin + r;
        const Ray ray = pixel_center_ray(intr, c2w, int(p % w), int(p / w));
        origins[r] = ray.origin;
        ray_dirs[r] = ray.direction;
        counts[r] = march(origins[r], ray_dirs[r], 0.0f, 0.5f, max_s, &t_buf[size_t(r) * max_s * 2]);
      }
    }, 64);
    std::vector<int64_t> offsets(static_cast<size_t>(nr) + 1, 0);
    for (int64_t r = 0; r < nr; ++r) offsets[r + 1] = offsets[r] + counts[r];
    const int64_t ns = offsets[nr];
    pos.resize(size_t(ns) * 3);
    dirs.resize(size_t(ns) * 3);
    sigma.resize(size_t(ns));
    rgb.resize(size_t(ns) * 3);
    t0s.resize(size_t(ns));
    t1s.resize(size_t(ns));
    ThreadPool::global().parallel_for(nr, [&](int64_t b, int64_t e, int) {
      for (int64_t r = b; r < e; ++r) {
        for (int k = 0; k < counts[r]; ++k) {
          const float* t = &t_buf[(size_t(r) * max_s + k) * 2];
          const Eigen::Vector3f p = to_unit(origins[r] + ray_dirs[r] * (0.5f * (t[0] + t[1])));
          const int64_t s = offsets[r] + k;
          for (int a = 0; a < 3; ++a) {
            pos[s * 3 + a] = std::clamp(p[a], 0.0f, 1.0f);
            dirs[s * 3 + a] = ray_dirs[r][a];
          }
          t0s[s] = t[0];
          t1s[s] = t[1];
        }
      }
    }, 64);
    if (ns > 0) m_field->forward(pos.data(), dirs.data(), ns, m_params.data(), sigma.data(), rgb.data(), false);
    CompositeOptions copts;
    copts.t_stop = opts.transmittance_stop;
    copts.background = opts.background;
    CompositeOutputs couts;
    couts.rgb = &out.rgb.data[size_t(begin) * 3];
    couts.opacity = &out.opacity[size_t(begin)];
    couts.depth = &out.depth[size_t(begin)];
    couts.n_composited = n_used.data();
    n_used.assign(size_t(nr), 0);
    composite_forward(PackedSamples{nr, offsets.data(), t0s.data(), t1s.data()}, sigma.data(), rgb.data(), copts, couts);
    for (int64_t r = 0; r < nr; ++r) {
      const int64_t p = begin + r;
      // Mean hit distance (the composited depth is unnormalised).
      if (out.opacity[p] > 0) out.depth[p] /= out.opacity[p];
      out.samples[p] = float(counts[r]);
    }
  }
  return out;
}

}  // namespace pleno
