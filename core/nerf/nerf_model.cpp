#include "core/nerf/nerf_model.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>

#include "core/util/error.h"
#include "core/camera/rays.h"
#include "core/render/sampler.h"
#include "core/util/thread_pool.h"
#include "core/render/volume_renderer.h"

namespace pleno {

NerfModel::NerfModel(const nlohmann::json& field_config, const Eigen::AlignedBox3d& aabb, int occupancy_resolution,
                     int occupancy_cascades, const SceneSpace& space, int march_steps)
    : m_field(make_field(field_config)),
      m_sampling(m_field->sampling()),
      m_aabb(aabb),
      m_grid(m_sampling.hierarchical() ? 1 : occupancy_resolution, m_sampling.hierarchical() ? 1 : occupancy_cascades) {
  if (aabb.isEmpty() || !(aabb.sizes().minCoeff() > 0)) throw Error(error_text("", "aabb", "expected a non-empty scene box"));
  m_box = aabb.cast<float>();
  m_min = aabb.min().cast<float>();
  m_inv_size = aabb.sizes().cast<float>().cwiseInverse();
  // sqrt(3) / march_steps of the inner cube's side (the whole box with one cascade).
  if (march_steps < 1) throw Error(error_text("", "march_steps", "expected a positive number of steps"));
  m_march_steps = march_steps;
  m_step = float(std::sqrt(3.0) / double(march_steps) * aabb.sizes().maxCoeff() / double(1 << (m_grid.cascades() - 1)));
  m_cone = m_grid.cascades() > 1 ? 1.0f / 256.0f : 0.0f;
  m_space = space;
  if (m_space.contracted()) {
    if (m_sampling.hierarchical())
      throw Error(error_text("", "scene", "contraction needs an occupancy-grid model (ngp); nerf samples the scene box"));
    if (m_grid.cascades() != 1)
      throw Error(error_text("", "occupancy.cascades", "expected 1 with contraction (contracted space is one cube)"));
    if (m_grid.resolution() % 4 != 0)
      throw Error(error_text("", "occupancy.resolution", "expected a multiple of 4 with contraction"));
    // sqrt(3) / march_steps of the side, for the inner cube (side 2 radius).
    m_step = float(std::sqrt(3.0) / double(march_steps) * 2.0 * double(m_space.radius));
  }
  m_params.assign(m_field->n_params() * (hierarchical() ? 2 : 1), 0.0f);
  init_params(1);
}

NerfModel::NerfModel(const NerfModel& o)
    : m_field(make_field(o.m_field->config())),
      m_sampling(o.m_sampling),
      m_aabb(o.m_aabb),
      m_box(o.m_box),
      m_min(o.m_min),
      m_inv_size(o.m_inv_size),
      m_step(o.m_step),
      m_march_steps(o.m_march_steps),
      m_cone(o.m_cone),
      m_space(o.m_space),
      m_params(o.m_params),
      m_grid(o.m_grid) {}

std::vector<ParamGroup> NerfModel::param_groups() const {
  std::vector<ParamGroup> out = m_field->param_groups();
  if (hierarchical()) append_param_groups(&out, m_field->param_groups(), m_field->n_params(), "coarse");
  return out;
}

void NerfModel::init_params(uint64_t seed) {
  m_field->init_params(m_params.data(), seed);
  if (hierarchical()) m_field->init_params(m_params.data() + m_field->n_params(), seed + 1000);
}

Eigen::Vector3f NerfModel::to_unit(const Eigen::Vector3f& p) const {
  if (m_space.contracted()) return m_space.to_unit(p);
  return (p - m_min).cwiseProduct(m_inv_size);
}

int NerfModel::march(const Eigen::Vector3f& origin, const Eigen::Vector3f& dir, float near, float jitter,
                     int max_samples, float* t_out) const {
  return march_at(origin, dir, near, jitter, m_step, max_samples, t_out);
}

int NerfModel::march_at(const Eigen::Vector3f& origin, const Eigen::Vector3f& dir, float near, float jitter,
                        float step, int max_samples, float* t_out) const {
  if (m_space.contracted())
    return march_contracted(m_grid, m_space, origin, dir, std::max(near, 0.0f), m_space.far_t(origin, dir), step,
                            jitter, max_samples, t_out);
  OccupancyGrid::MarchRay ray;
  if (!box_ray(origin, dir, near, jitter, max_samples, t_out, &ray)) return 0;
  return m_grid.march(ray.o, ray.d, ray.t0, ray.t1, step, jitter, max_samples, t_out, m_cone);
}

bool NerfModel::box_ray(const Eigen::Vector3f& origin, const Eigen::Vector3f& dir, float near, float jitter,
                        int max_samples, float* t_out, OccupancyGrid::MarchRay* ray) const {
  const RayInterval hit = intersect_aabb(origin, dir, m_box, near);
  if (hit.empty()) return false;
  // The grid marches in box units per world t.
  const Eigen::Vector3f o = to_unit(origin);
  const Eigen::Vector3f d = dir.cwiseProduct(m_inv_size);
  for (int a = 0; a < 3; ++a) {
    ray->o[a] = o[a];
    ray->d[a] = d[a];
  }
  ray->t0 = hit.t_near;
  ray->t1 = hit.t_far;
  ray->jitter = jitter;
  ray->max_samples = max_samples;
  ray->t_out = t_out;
  return true;
}

void NerfModel::density_world(const float* pos_world, int64_t n, float* sigma) const {
  std::vector<float> unit(static_cast<size_t>(n) * 3);
  if (m_space.contracted()) {
    for (int64_t i = 0; i < n; ++i)
      Eigen::Vector3f::Map(unit.data() + 3 * i) = m_space.to_unit(Eigen::Vector3f::Map(pos_world + 3 * i));
  } else {
    for (int64_t i = 0; i < n; ++i)
      for (int a = 0; a < 3; ++a) unit[i * 3 + a] = (pos_world[i * 3 + a] - m_min[a]) * m_inv_size[a];
  }
  m_field->density(unit.data(), n, m_params.data(), sigma);
}

// A cell's value is the optical thickness of one step of instant-ngp's length there
// (reference_step_size(), not the march's step), so that its threshold (1% opacity) selects
// the same cells whatever march_steps is. Measured against the march's own step, which is
// twice as long at the default 512 march steps, the grid kept cells half as dense: scattered
// cells of density ~1 all over the empty box (lego_half: the 2,000-step grid's occupied cells
// spanned the whole box), which the training rays sampled and the march could not jump over.
// Per step on lego_half (1,000 steps, 20 test views): 29.99 dB against 29.76, 4.5 trained
// samples a ray against 5.4 (bench/RESULTS.md).
void NerfModel::update_grid(uint64_t seed, float decay, float fraction) {
  if (hierarchical()) return;
  const float step = reference_step_size();
  if (m_space.contracted()) {
    // Outside the inner region the step is longer (the radial one, SceneSpace::max_world_step_at).
    m_grid.update(
        [&](const float* pos, int64_t n, float* sigma) {
          m_field->density(pos, n, m_params.data(), sigma);
          for (int64_t i = 0; i < n; ++i) sigma[i] *= m_space.max_world_step_at(pos + 3 * i, m_step) / m_step;
        },
        step, seed, decay, fraction);
    return;
  }
  m_grid.update([&](const float* pos, int64_t n, float* sigma) { m_field->density(pos, n, m_params.data(), sigma); },
                step, seed, decay, fraction);
}

SampleBuffer NerfModel::march_rays(const Eigen::Vector3f* origins, const Eigen::Vector3f* dirs, const float* jitter,
                                   int64_t n, float near, int max_samples) const {
  return pack_marches(n, max_samples, [&](int64_t r, float* t_out) {
    return march(origins[r], dirs[r], near, jitter ? jitter[r] : 0.5f, max_samples, t_out);
  });
}

// Field inputs of every sample of every ray: the box position (clamped to [0, 1]^3) at the
// sample's t along the ray, and the ray's direction.
void NerfModel::sample_inputs(const SampleBuffer& sb, const Eigen::Vector3f* origins, const Eigen::Vector3f* dirs,
                              std::vector<float>* pos, std::vector<float>* sample_dirs) const {
  const std::vector<int64_t>& offsets = sb.offsets;
  const int64_t ns = sb.n_samples();
  pos->resize(size_t(ns) * 3);
  sample_dirs->resize(size_t(ns) * 3);
  float* p_out = pos->data();
  float* d_out = sample_dirs->data();
  ThreadPool::global().parallel_for(sb.n_rays(), [&](int64_t b, int64_t e, int) {
    for (int64_t r = b; r < e; ++r)
      for (int64_t s = offsets[size_t(r)]; s < offsets[size_t(r) + 1]; ++s) {
        const Eigen::Vector3f p = to_unit(origins[r] + dirs[r] * sb.t[size_t(s)]);
        for (int a = 0; a < 3; ++a) {
          p_out[s * 3 + a] = std::clamp(p[a], 0.0f, 1.0f);
          d_out[s * 3 + a] = dirs[r][a];
        }
      }
  }, 64);
}

void NerfModel::march_round(const std::vector<int32_t>& alive, const Eigen::Vector3f* origins,
                            const Eigen::Vector3f* dirs, const float* jitter, float near, float step,
                            const std::vector<float>& t_resume, int steps, const std::function<int(int32_t)>& room_of,
                            SampleBuffer* m, std::vector<Eigen::Vector3f>* ro, std::vector<Eigen::Vector3f>* rd,
                            std::vector<float>* seg) const {
  ThreadPool& pool = ThreadPool::global();
  const int64_t na = int64_t(alive.size());
  // Into fixed slots of `steps` samples per ray, then packed.
  seg->resize(size_t(na) * size_t(steps) * 2);
  m->offsets.assign(size_t(na) + 1, 0);
  ro->resize(size_t(na));
  rd->resize(size_t(na));
  std::vector<int> counts(static_cast<size_t>(na), 0);
  pool.parallel_for(na, [&](int64_t b, int64_t e, int) {
    // The bounded box's rays go to the grid together (it interleaves their walks).
    std::vector<OccupancyGrid::MarchRay> batch;
    if (!m_space.contracted()) batch.reserve(size_t(e - b));
    for (int64_t i = b; i < e; ++i) {
      const int32_t r = alive[size_t(i)];
      (*ro)[size_t(i)] = origins[r];
      (*rd)[size_t(i)] = dirs[r];
      float* slot = seg->data() + size_t(i) * size_t(steps) * 2;
      // The first round starts at the box with the ray's jitter; later rounds resume exactly
      // where the last sample ended, on the same step lattice.
      const float t = t_resume[size_t(r)];
      const float from = t < 0.0f ? near : t, jit = t < 0.0f ? (jitter ? jitter[r] : 0.5f) : 0.0f;
      if (m_space.contracted()) {
        counts[size_t(i)] = march_at(origins[r], dirs[r], from, jit, step, room_of(r), slot);
      } else if (OccupancyGrid::MarchRay ray; box_ray(origins[r], dirs[r], from, jit, room_of(r), slot, &ray)) {
        ray.count = &counts[size_t(i)];
        batch.push_back(ray);
      }
    }
    m_grid.march_many(batch.data(), int64_t(batch.size()), step, m_cone);
  }, 64);
  for (int64_t i = 0; i < na; ++i) m->offsets[size_t(i) + 1] = m->offsets[size_t(i)] + counts[size_t(i)];
  m->resize_samples();
  pool.parallel_for(na, [&](int64_t b, int64_t e, int) {
    for (int64_t i = b; i < e; ++i) {
      const float* slot = seg->data() + size_t(i) * size_t(steps) * 2;
      for (int64_t s = m->offsets[size_t(i)], k = 0; s < m->offsets[size_t(i) + 1]; ++s, ++k) {
        m->t0[size_t(s)] = slot[2 * k];
        m->t1[size_t(s)] = slot[2 * k + 1];
        m->t[size_t(s)] = 0.5f * (slot[2 * k] + slot[2 * k + 1]);
      }
    }
  }, 64);
}

SampleBuffer NerfModel::march_to_opacity(const Eigen::Vector3f* origins, const Eigen::Vector3f* dirs,
                                        const float* jitter, int64_t n, float near, int max_samples, float t_stop,
                                        int64_t budget, std::vector<float>* pos_out,
                                        std::vector<float>* dirs_out, UninitVector<float>* encoding_out,
                                        std::vector<int64_t>* encoding_rows, int64_t* evaluated, bool feed_grid) {
  ThreadPool& pool = ThreadPool::global();
  constexpr int kMinRoundSteps = 4;
  const int max_per_ray = std::max(1, max_samples);
  // Per ray: optical depth so far (double, as the compositor), where to resume, samples taken.
  std::vector<double> S(static_cast<size_t>(n), 0.0);
  std::vector<float> t_resume(static_cast<size_t>(n), -1.0f);  // < 0: not marched yet
  std::vector<int> taken(static_cast<size_t>(n), 0);
  std::vector<int64_t> kept(static_cast<size_t>(n), 0);  // samples kept so far
  // Every round's march as it was evaluated, and how many of each live ray's samples it keeps
  // (the first counts[i] of ray i's). Nothing is compacted per round: the kept samples are
  // copied once, into the ray-major output, and the (wide) encodings not at all.
  struct Round {
    std::vector<int32_t> rays;    // live rays of the round
    std::vector<int32_t> counts;  // [rays]: samples kept of each
    SampleBuffer m;               // the round's march, [rays]
    std::vector<float> pos, dirs;
    int64_t enc_base = 0;  // row of the round's first sample in *encoding_out
  };
  std::vector<Round> rounds;
  std::vector<int32_t> alive(static_cast<size_t>(n));
  for (int64_t r = 0; r < n; ++r) alive[size_t(r)] = int32_t(r);
  const int64_t ew = encoding_out ? m_field->encoding_width() : 0;
  if (encoding_out) encoding_out->clear();
  std::vector<float> seg, sigma;
  std::vector<Eigen::Vector3f> ro, rd;
  int64_t n_evaluated = 0, kept_total = 0;
  int last_steps = 0;
  while (!alive.empty()) {
    const int64_t na = int64_t(alive.size());
    // The budget's remaining samples spread over the live rays: the first round gives every ray
    // the mean a trained ray keeps, later ones what is left of the budget (what the rays still
    // alive can keep in all), at least 1.5x the last round's (a long ray needs few rounds). A
    // round of the whole budget every time evaluated 1.7x the trained samples on lego_half, the
    // waste being the part of a round behind where each ray turned opaque.
    // Without a budget the rounds grow from kMinRoundSteps.
    const int64_t left = budget > 0 ? std::max<int64_t>(budget - kept_total, 0) : 0;
    const int steps = int(std::clamp<int64_t>(std::max<int64_t>(left / na, (3 * int64_t(last_steps) + 1) / 2),
                                              std::min(kMinRoundSteps, max_per_ray), max_per_ray));
    last_steps = steps;
    auto room_of = [&](int32_t r) { return std::min(steps, max_per_ray - taken[size_t(r)]); };
    Round round;
    round.enc_base = n_evaluated;
    SampleBuffer& m = round.m;
    march_round(alive, origins, dirs, jitter, near, m_step, t_resume, steps, room_of, &m, &ro, &rd, &seg);
    const int64_t ns = m.n_samples();
    sample_inputs(m, ro.data(), rd.data(), &round.pos, &round.dirs);
    sigma.resize(size_t(ns));
    if (ns > 0) {
      float* enc = nullptr;
      if (ew > 0) {
        encoding_out->resize(size_t((n_evaluated + ns) * ew));
        enc = encoding_out->data() + n_evaluated * ew;
      }
      m_field->density_encoded(round.pos.data(), ns, m_params.data(), sigma.data(), enc);
      if (feed_grid && m_space.contracted()) {
        // Each sample's own step (they grow outside the inner region) as its optical thickness.
        std::vector<float> thick(static_cast<size_t>(ns));
        for (int64_t k = 0; k < ns; ++k) thick[size_t(k)] = sigma[size_t(k)] * ((m.t1[size_t(k)] - m.t0[size_t(k)]) / m_step);
        m_grid.accumulate(round.pos.data(), thick.data(), ns, reference_step_size());
      } else if (feed_grid) {
        m_grid.accumulate(round.pos.data(), sigma.data(), ns, reference_step_size());
      }
    }
    n_evaluated += ns;
    // Each ray keeps the round's samples before its termination; it is done when opaque, or
    // when marching found fewer samples than it had room for (nothing more in the grid).
    round.counts.resize(static_cast<size_t>(na));
    std::vector<uint8_t> done(static_cast<size_t>(na), 0);
    pool.parallel_for(na, [&](int64_t b, int64_t e, int) {
      for (int64_t i = b; i < e; ++i) {
        const int32_t r = alive[size_t(i)];
        const int64_t sb = m.offsets[size_t(i)], se = m.offsets[size_t(i) + 1];
        bool opaque = false;
        round.counts[size_t(i)] = int32_t(composite_count_continue(&S[size_t(r)], &opaque, sb, se, m.t0.data(),
                                                                   m.t1.data(), sigma.data(), t_stop));
        kept[size_t(r)] += round.counts[size_t(i)];
        const int room = room_of(r);
        taken[size_t(r)] += int(se - sb);
        if (se > sb) t_resume[size_t(r)] = m.t1[size_t(se - 1)];
        done[size_t(i)] = opaque || se - sb < room || taken[size_t(r)] >= max_per_ray;
      }
    }, 64);
    round.rays = alive;
    rounds.push_back(std::move(round));
    // With a budget, the rays from the first whose samples so far overflow it (with those of
    // the rays before it) are past what the caller trains whatever they keep later: they stop.
    int64_t cut = n;
    kept_total = 0;
    if (budget > 0) {
      cut = rays_within_budget(n, budget, [&](int64_t r) { return kept[size_t(r)]; });
      for (int64_t r = 0; r < cut; ++r) kept_total += kept[size_t(r)];
    }
    size_t keep = 0;
    for (size_t i = 0; i < alive.size(); ++i)
      if (!done[i] && alive[i] < cut) alive[keep++] = alive[i];
    alive.resize(keep);
  }
  // Pack ray after ray: a ray's samples are its rounds' kept samples in round order.
  SampleBuffer out;
  out.offsets.assign(size_t(n) + 1, 0);
  for (const Round& rr : rounds)
    for (size_t i = 0; i < rr.rays.size(); ++i) out.offsets[size_t(rr.rays[i]) + 1] += rr.counts[i];
  for (int64_t r = 0; r < n; ++r) out.offsets[size_t(r) + 1] += out.offsets[size_t(r)];
  const int64_t total = out.n_samples();
  out.resize_samples();
  pos_out->resize(size_t(total) * 3);
  dirs_out->resize(size_t(total) * 3);
  if (encoding_rows) encoding_rows->resize(size_t(total));
  std::vector<int64_t> fill(out.offsets.begin(), out.offsets.end() - 1);  // next free slot of each ray
  for (const Round& rr : rounds) {
    pool.parallel_for(int64_t(rr.rays.size()), [&](int64_t b, int64_t e, int) {
      for (int64_t i = b; i < e; ++i) {
        const int32_t r = rr.rays[size_t(i)];
        const int64_t src = rr.m.offsets[size_t(i)], c = rr.counts[size_t(i)], dst = fill[size_t(r)];
        std::copy_n(rr.m.t0.begin() + src, c, out.t0.begin() + dst);
        std::copy_n(rr.m.t1.begin() + src, c, out.t1.begin() + dst);
        std::copy_n(rr.m.t.begin() + src, c, out.t.begin() + dst);
        std::copy_n(rr.pos.begin() + 3 * src, 3 * c, pos_out->begin() + 3 * dst);
        std::copy_n(rr.dirs.begin() + 3 * src, 3 * c, dirs_out->begin() + 3 * dst);
        if (encoding_rows)
          for (int64_t k = 0; k < c; ++k) (*encoding_rows)[size_t(dst + k)] = rr.enc_base + src + k;
        fill[size_t(r)] += c;
      }
    }, 256);
  }
  if (evaluated) *evaluated += n_evaluated;
  return out;
}

int pixel_rays_side(int n) {
  for (int s = 1; s <= 4; ++s)
    if (s * s == n) return s;
  return 0;
}

namespace {

// pixel_rays_side(n), or pleno::Error when n is not 1, 4, 9 or 16.
int checked_pixel_rays_side(int n) {
  const int side = pixel_rays_side(n);
  if (side == 0) throw Error(error_text("", "pixel_rays", "expected 1, 4, 9 or 16 rays a pixel, got " + std::to_string(n)));
  return side;
}

}  // namespace

void NerfModel::set_render_pixel_rays(int n) {
  checked_pixel_rays_side(n);
  m_pixel_rays = n;
}

RenderedImage NerfModel::render(const Intrinsics& intr, const Pose& c2w, const RenderOptions& opts) const {
  if (hierarchical()) return render_hierarchical(intr, c2w, opts);
  const int w = intr.width, h = intr.height;
  const int n_sub = opts.pixel_rays > 0 ? opts.pixel_rays : m_pixel_rays, side = checked_pixel_rays_side(n_sub);
  RenderedImage out;
  out.rgb = ImageF(w, h, 3);
  out.opacity.assign(size_t(w) * h, 0.0f);
  // A pixel's rays add their share of colour, opacity and composited depth here; the depths are
  // normalised at the end (with one ray a pixel every operation is exact: x / 1, 0 + x).
  out.depth.assign(size_t(w) * h, 0.0f);
  out.samples.assign(size_t(w) * h, 0.0f);
  // Ray q is sub-pixel q % n_sub of pixel q / n_sub.
  const int64_t n_rays_all = int64_t(w) * h * n_sub;
  ThreadPool& pool = ThreadPool::global();
  // Rays are marched and evaluated in rounds of a few samples each, and a ray leaves the
  // rounds once it is opaque (transmittance below transmittance_stop) or has nothing more in
  // the grid: the samples behind a surface (about 40% of what marching whole rays finds on a
  // trained lego) are never marched or evaluated. Every round takes about round_samples
  // samples in all (more per ray as rays finish), so the field still gets large batches.
  const int64_t round_samples = std::max<int64_t>(4096, int64_t(opts.rays_per_batch) * 8);
  constexpr int kMinRoundSteps = 8;
  const int max_per_ray = std::max(1, opts.max_samples_per_ray);
  const float step = step_for(opts.march_steps > 0 ? opts.march_steps : render_march_steps());
  std::vector<float> pos, dirs, sigma, rgb, seg;
  std::vector<Eigen::Vector3f> ro, rd;  // origins and directions of the live rays
  SampleBuffer m;                       // this round's samples of the live rays
  for (int64_t begin = 0; begin < n_rays_all; begin += opts.rays_per_batch) {
    const int64_t nr = std::min<int64_t>(opts.rays_per_batch, n_rays_all - begin);
    std::vector<Eigen::Vector3f> origins(static_cast<size_t>(nr)), ray_dirs(static_cast<size_t>(nr));
    pool.parallel_for(nr, [&](int64_t b, int64_t e, int) {
      for (int64_t r = b; r < e; ++r) {
        const int64_t q = begin + r, p = q / n_sub;
        const int k = int(q % n_sub);
        const Ray ray = pixel_ray(intr, c2w, double(p % w) + (k % side + 0.5) / side,
                                  double(p / w) + (k / side + 0.5) / side);
        origins[size_t(r)] = ray.origin;
        ray_dirs[size_t(r)] = ray.direction;
      }
    }, 256);
    std::vector<RayCompositeState> state(static_cast<size_t>(nr));
    std::vector<float> t_resume(static_cast<size_t>(nr), -1.0f);  // < 0: not marched yet
    std::vector<int> evaluated(static_cast<size_t>(nr), 0);
    std::vector<int32_t> alive(static_cast<size_t>(nr));
    for (int64_t r = 0; r < nr; ++r) alive[size_t(r)] = int32_t(r);
    while (!alive.empty()) {
      const int64_t na = int64_t(alive.size());
      const int min_steps = std::min(kMinRoundSteps, max_per_ray);
      const int steps = int(std::clamp<int64_t>(round_samples / na, min_steps, max_per_ray));
      // Samples a live ray may take this round.
      auto room_of = [&](int32_t r) { return std::min(steps, max_per_ray - evaluated[size_t(r)]); };
      march_round(alive, origins.data(), ray_dirs.data(), nullptr, 0.0f, step, t_resume, steps, room_of, &m, &ro, &rd,
                  &seg);
      const int64_t ns = m.n_samples();
      sample_inputs(m, ro.data(), rd.data(), &pos, &dirs);
      sigma.resize(size_t(ns));
      rgb.resize(size_t(ns) * 3);
      if (ns > 0) m_field->forward(pos.data(), dirs.data(), ns, m_params.data(), sigma.data(), rgb.data(), false);
      // Composite the round onto each ray; a ray is done when opaque, or when marching found
      // fewer samples than it had room for (the grid has nothing more along it).
      std::vector<uint8_t> done(static_cast<size_t>(na), 0);
      pool.parallel_for(na, [&](int64_t b, int64_t e, int) {
        for (int64_t i = b; i < e; ++i) {
          const int32_t r = alive[size_t(i)];
          const int64_t sb = m.offsets[size_t(i)], se = m.offsets[size_t(i) + 1];
          const int room = room_of(r);  // as it was when marching (evaluated is updated below)
          RayCompositeState& st = state[size_t(r)];
          composite_continue(st, sb, se, m.t0.data(), m.t1.data(), sigma.data(), rgb.data(), opts.transmittance_stop);
          evaluated[size_t(r)] += int(se - sb);
          if (se > sb) t_resume[size_t(r)] = m.t1[size_t(se - 1)];
          done[size_t(i)] = st.stopped || se - sb < room || evaluated[size_t(r)] >= max_per_ray;
        }
      }, 64);
      size_t keep = 0;
      for (size_t i = 0; i < alive.size(); ++i)
        if (!done[i]) alive[keep++] = alive[i];
      alive.resize(keep);
    }
    for (int64_t r = 0; r < nr; ++r) {
      const size_t p = size_t((begin + r) / n_sub);
      float rgb_r[3], opacity_r, depth_r;
      composite_finish(state[size_t(r)], opts.background.data(), rgb_r, &opacity_r, &depth_r);
      for (int c = 0; c < 3; ++c) out.rgb.data[p * 3 + c] += rgb_r[c] / float(n_sub);
      out.opacity[p] += opacity_r / float(n_sub);
      if (opacity_r > 0) out.depth[p] += depth_r / float(n_sub);
      out.samples[p] += float(evaluated[size_t(r)]);
    }
  }
  // Mean hit distance (the composited depth is unnormalised); kNoDepth where nothing was hit.
  for (size_t p = 0; p < out.depth.size(); ++p) out.depth[p] = out.opacity[p] > 0 ? out.depth[p] / out.opacity[p] : kNoDepth;
  return out;
}

SampleBuffer NerfModel::coarse_samples(const Eigen::Vector3f* origins, const Eigen::Vector3f* dirs, int64_t n,
                                       float near, bool jitter, uint64_t seed) const {
  std::vector<RayInterval> iv(static_cast<size_t>(n));
  ThreadPool::global().parallel_for(
      n,
      [&](int64_t b, int64_t e, int) {
        for (int64_t r = b; r < e; ++r) iv[size_t(r)] = intersect_aabb(origins[r], dirs[r], m_box, near);
      },
      256);
  StratifiedOptions so;
  so.n_samples = m_sampling.n_coarse;
  so.jitter = jitter;
  so.seed = seed;
  return sample_stratified(iv, so);
}

SampleBuffer NerfModel::fine_samples(const SampleBuffer& coarse, const float* coarse_weights, bool jitter,
                                     uint64_t seed) const {
  // NeRF's pdf: weights + epsilon, normalised per ray (a ray that sees nothing samples uniformly).
  std::vector<float> w(coarse_weights, coarse_weights + coarse.n_samples());
  for (float& v : w) v = std::max(0.0f, v) + m_sampling.pdf_epsilon;
  ImportanceOptions io;
  io.n_samples = m_sampling.n_fine;
  io.jitter = jitter;
  io.seed = seed;
  io.uniform_mix = 0.0f;
  return sample_importance(coarse.view(), w.data(), io);
}

RenderedImage NerfModel::render_hierarchical(const Intrinsics& intr, const Pose& c2w, const RenderOptions& opts) const {
  const int w = intr.width, h = intr.height;
  RenderedImage out;
  out.rgb = ImageF(w, h, 3);
  out.opacity.assign(size_t(w) * h, 0.0f);
  out.depth.assign(size_t(w) * h, std::numeric_limits<float>::infinity());
  out.samples.assign(size_t(w) * h, 0.0f);
  const int64_t n_pixels = int64_t(w) * h;
  // Each ray costs 2 n_coarse + n_fine network evaluations: batches of rays small enough that
  // their samples' buffers stay a few tens of MB.
  const int64_t batch = std::clamp<int64_t>((int64_t(1) << 18) / std::max(1, m_sampling.evaluations_per_ray()), 1,
                                            std::max(1, opts.rays_per_batch));
  CompositeOptions copts;
  copts.t_stop = opts.transmittance_stop;
  copts.background = opts.background;
  std::vector<float> pos, dirs, sigma, rgb, weights, ray_rgb(size_t(batch) * 3);
  for (int64_t begin = 0; begin < n_pixels; begin += batch) {
    const int64_t nr = std::min<int64_t>(batch, n_pixels - begin);
    std::vector<Eigen::Vector3f> origins(static_cast<size_t>(nr)), ray_dirs(static_cast<size_t>(nr));
    ThreadPool::global().parallel_for(
        nr,
        [&](int64_t b, int64_t e, int) {
          for (int64_t r = b; r < e; ++r) {
            const int64_t p = begin + r;
            const Ray ray = pixel_center_ray(intr, c2w, int(p % w), int(p / w));
            origins[size_t(r)] = ray.origin;
            ray_dirs[size_t(r)] = ray.direction;
          }
        },
        256);
    // Coarse pass: only its weights are used (they place the fine samples).
    const SampleBuffer coarse = coarse_samples(origins.data(), ray_dirs.data(), nr, 0.0f, false, 0);
    const int64_t nc = coarse.n_samples();
    sample_inputs(coarse, origins.data(), ray_dirs.data(), &pos, &dirs);
    sigma.resize(size_t(nc));
    rgb.resize(size_t(nc) * 3);
    weights.resize(size_t(nc));
    if (nc > 0) m_field->forward(pos.data(), dirs.data(), nc, coarse_params(), sigma.data(), rgb.data(), false);
    CompositeOutputs cw;
    cw.rgb = ray_rgb.data();
    cw.weights = weights.data();
    composite_forward(coarse.view(), sigma.data(), rgb.data(), copts, cw);
    // Fine pass: the image.
    const SampleBuffer fine = fine_samples(coarse, weights.data(), false, 0);
    const int64_t nf = fine.n_samples();
    sample_inputs(fine, origins.data(), ray_dirs.data(), &pos, &dirs);
    sigma.resize(size_t(nf));
    rgb.resize(size_t(nf) * 3);
    if (nf > 0) m_field->forward(pos.data(), dirs.data(), nf, m_params.data(), sigma.data(), rgb.data(), false);
    CompositeOutputs couts;
    couts.rgb = &out.rgb.data[size_t(begin) * 3];
    couts.opacity = &out.opacity[size_t(begin)];
    couts.depth = &out.depth[size_t(begin)];
    composite_forward(fine.view(), sigma.data(), rgb.data(), copts, couts);
    for (int64_t r = 0; r < nr; ++r) {
      const int64_t p = begin + r;
      if (out.opacity[size_t(p)] > 0) out.depth[size_t(p)] /= out.opacity[size_t(p)];
      out.samples[size_t(p)] = float(coarse.count(r) + fine.count(r));
    }
  }
  return out;
}

}  // namespace pleno
