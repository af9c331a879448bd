#include "core/export/mesh_export.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <random>

#include "core/util/error.h"
#include "core/camera/rays.h"
#include "core/nerf/probes.h"
#include "core/util/thread_pool.h"

namespace pleno {

namespace {

double now_seconds() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

// Occupancy cells dilated by one cell in every direction, looked up by box point.
class DilatedOccupancy {
 public:
  explicit DilatedOccupancy(const OccupancyGrid& grid) : m_res(grid.resolution()) {
    const int r = m_res;
    std::vector<uint8_t> occ(size_t(r) * r * r);
    for (int z = 0; z < r; ++z)
      for (int y = 0; y < r; ++y)
        for (int x = 0; x < r; ++x) occ[idx(x, y, z)] = grid.occupied((x + 0.5f) / r, (y + 0.5f) / r, (z + 0.5f) / r);
    // Separable dilation: along x, then y, then z.
    m_bits = occ;
    for (int axis = 0; axis < 3; ++axis) {
      std::vector<uint8_t> src = m_bits;
      for (int z = 0; z < r; ++z)
        for (int y = 0; y < r; ++y)
          for (int x = 0; x < r; ++x) {
            int c[3] = {x, y, z};
            uint8_t v = 0;
            for (int d = -1; d <= 1 && !v; ++d) {
              int q[3] = {c[0], c[1], c[2]};
              q[axis] = std::clamp(c[axis] + d, 0, r - 1);
              v = src[idx(q[0], q[1], q[2])];
            }
            m_bits[idx(x, y, z)] = v;
          }
    }
  }
  bool at(const Eigen::Vector3f& u) const {
    int c[3];
    for (int a = 0; a < 3; ++a) c[a] = std::clamp(int(std::floor(u[a] * m_res)), 0, m_res - 1);
    return m_bits[idx(c[0], c[1], c[2])] != 0;
  }

 private:
  size_t idx(int x, int y, int z) const { return (size_t(z) * size_t(m_res) + size_t(y)) * size_t(m_res) + size_t(x); }
  int m_res;
  std::vector<uint8_t> m_bits;
};

// Colours seen along -normal: a short ray from 2h outside the vertex to 2h inside, composited
// (weights normalised, so the result is the colour of what the ray hits, without background).
void colour_vertices(const NerfModel& model, float h, int kSamples, Mesh* mesh) {
  const int64_t nv = mesh->vertex_count();
  mesh->colours.assign(size_t(nv) * 3, 0.0f);
  const int64_t chunk = 1 << 15;
  const float dt = 4 * h / kSamples;
  std::vector<float> pos, dir, sigma, rgb;
  for (int64_t b = 0; b < nv; b += chunk) {
    const int64_t n = std::min(chunk, nv - b);
    pos.resize(size_t(n * kSamples) * 3);
    dir.resize(pos.size());
    sigma.resize(size_t(n * kSamples));
    rgb.resize(pos.size());
    ThreadPool::global().parallel_for(
        n,
        [&](int64_t i0, int64_t i1, int) {
          for (int64_t i = i0; i < i1; ++i) {
            const Eigen::Vector3f p = Eigen::Map<const Eigen::Vector3f>(&mesh->positions[size_t(b + i) * 3]);
            const Eigen::Vector3f nrm = Eigen::Map<const Eigen::Vector3f>(&mesh->normals[size_t(b + i) * 3]);
            for (int s = 0; s < kSamples; ++s) {
              const Eigen::Vector3f q = p + nrm * (2 * h - (s + 0.5f) * dt);
              const Eigen::Vector3f u = model.to_unit(q).cwiseMax(0.0f).cwiseMin(1.0f);
              const size_t k = size_t(i * kSamples + s) * 3;
              for (int a = 0; a < 3; ++a) {
                pos[k + size_t(a)] = u[a];
                dir[k + size_t(a)] = -nrm[a];
              }
            }
          }
        },
        256);
    model.field().forward(pos.data(), dir.data(), n * kSamples, model.params().data(), sigma.data(), rgb.data(), false);
    ThreadPool::global().parallel_for(
        n,
        [&](int64_t i0, int64_t i1, int) {
          for (int64_t i = i0; i < i1; ++i) {
            double T = 1, wsum = 0, c[3] = {0, 0, 0};
            for (int s = 0; s < kSamples; ++s) {
              const size_t k = size_t(i * kSamples + s);
              const double alpha = -std::expm1(-double(sigma[k]) * dt);
              const double w = T * alpha;
              for (int a = 0; a < 3; ++a) c[a] += w * rgb[k * 3 + size_t(a)];
              wsum += w;
              T *= 1 - alpha;
            }
            for (int a = 0; a < 3; ++a) {
              // No opacity along the short ray (should not happen at the iso-surface): the colour at
              // the vertex itself.
              const float v =
                  wsum > 1e-6 ? float(c[a] / wsum) : rgb[size_t(i * kSamples + kSamples / 2) * 3 + size_t(a)];
              mesh->colours[size_t(b + i) * 3 + size_t(a)] = std::clamp(v, 0.0f, 1.0f);
            }
          }
        },
        256);
  }
}

}  // namespace

float default_mesh_threshold(const NerfModel& model) {
  return kDefaultStepOpticalDepth / model.reference_step_size();
}

Mesh export_mesh(const NerfModel& model, const MeshExportOptions& o, MeshExportStats* stats) {
  if (o.resolution < 2 || o.resolution > 4096) throw_error("", "resolution", "expected 2..4096 samples");
  if (!(o.threshold >= 0) || !std::isfinite(o.threshold)) throw_error("", "threshold", "expected a density >= 0");
  if (o.colour_samples < 1 || o.colour_samples > 64) throw_error("", "colour_samples", "expected 1..64");
  Eigen::AlignedBox3d box = model.aabb();
  if (!o.box.isEmpty()) box = box.intersection(o.box);
  if (box.isEmpty() || !(box.sizes().minCoeff() > 0)) throw_error("", "crop", "the box does not overlap the scene box");
  const GridSpec g = grid_for_box(box.min().data(), box.max().data(), o.resolution);
  MarchingCubesOptions mo;
  mo.iso = o.threshold > 0 ? o.threshold : default_mesh_threshold(model);
  mo.outside_value = 0.0f;
  mo.close_boundary = true;
  mo.normals = true;
  mo.refine_steps = o.refine_steps;
  std::unique_ptr<DilatedOccupancy> occ;
  if (o.skip_empty && model.grid().updates() > 0) {
    occ = std::make_unique<DilatedOccupancy>(model.grid());
    mo.slice_mask = [&](int k, uint8_t* mask) {
      const float z = float(g.origin[2] + k * g.spacing[2]);
      ThreadPool::global().parallel_for(
          g.n[1],
          [&](int64_t j0, int64_t j1, int) {
            for (int64_t j = j0; j < j1; ++j) {
              const float y = float(g.origin[1] + double(j) * g.spacing[1]);
              for (int i = 0; i < g.n[0]; ++i) {
                const float x = float(g.origin[0] + i * g.spacing[0]);
                mask[size_t(j) * size_t(g.n[0]) + size_t(i)] = occ->at(model.to_unit(Eigen::Vector3f(x, y, z)));
              }
            }
          },
          8);
    };
  }
  MeshExportStats local;
  MeshExportStats& st = stats ? *stats : local;
  st.threshold = mo.iso;
  for (int a = 0; a < 3; ++a) st.grid[a] = g.n[a];
  Mesh mesh = marching_cubes([&](const float* p, int64_t n, float* v) { model.density_world(p, n, v); }, g, mo, &st.mc);
  if (o.colours && !mesh.empty()) {
    const double t = now_seconds();
    colour_vertices(model, float(std::max({g.spacing[0], g.spacing[1], g.spacing[2]})), o.colour_samples, &mesh);
    st.seconds_colour = now_seconds() - t;
  }
  return mesh;
}

Mesh export_point_cloud(const NerfModel& model, const std::vector<View>& views, const PointCloudOptions& o,
                        PointCloudStats* stats) {
  if (o.max_points < 1) throw_error("", "max_points", "expected at least 1");
  PointCloudStats local;
  PointCloudStats& st = stats ? *stats : local;
  // Reservoir sampling keeps memory at max_points whatever the number of views.
  struct Point {
    float p[3], c[3], d[3];
  };
  std::vector<Point> keep;
  keep.reserve(size_t(std::min<int64_t>(o.max_points, int64_t(1) << 22)));
  std::mt19937_64 rng(o.seed);
  int64_t seen = 0;
  RenderOptions ro;
  ro.background = Eigen::Vector3f::Zero();  // premultiplied colour, divided by the opacity below
  for (const View& v : views) {
    const double t = now_seconds();
    const RenderedImage img = model.render(v.intrinsics, v.c2w, ro);
    st.seconds_render += now_seconds() - t;
    ++st.views;
    const RayBatch rays = image_rays(v.intrinsics, v.c2w);
    const int64_t n = int64_t(v.width()) * v.height();
    st.pixels += n;
    for (int64_t i = 0; i < n; ++i) {
      const float a = img.opacity[size_t(i)], d = img.depth[size_t(i)];
      if (!(a > o.min_opacity) || !std::isfinite(d)) continue;
      Point q;
      const Eigen::Vector3f p = rays.origin(i) + d * rays.direction(i);
      if (!o.box.isEmpty() && !o.box.contains(p.cast<double>())) continue;
      for (int c = 0; c < 3; ++c) {
        q.p[c] = p[c];
        q.c[c] = std::clamp(img.rgb.data[size_t(i) * 3 + size_t(c)] / a, 0.0f, 1.0f);
        q.d[c] = rays.direction(i)[c];
      }
      ++seen;
      if (int64_t(keep.size()) < o.max_points) {
        keep.push_back(q);
      } else {
        const int64_t r = int64_t(rng() % uint64_t(seen));
        if (r < o.max_points) keep[size_t(r)] = q;
      }
    }
  }
  st.candidates = seen;
  Mesh m;
  const int64_t np = int64_t(keep.size());
  m.positions.resize(size_t(np) * 3);
  m.colours.resize(size_t(np) * 3);
  for (int64_t i = 0; i < np; ++i)
    for (int c = 0; c < 3; ++c) {
      m.positions[size_t(i) * 3 + size_t(c)] = keep[size_t(i)].p[c];
      m.colours[size_t(i) * 3 + size_t(c)] = keep[size_t(i)].c[c];
    }
  if (o.normals && np > 0) {
    // The density-gradient normals of the viewer and the renderer (core/nerf/probes.h), pointing
    // out of the surface; towards the camera that saw the point where the gradient vanishes.
    m.normals.resize(size_t(np) * 3);
    const int64_t chunk = 1 << 15;
    for (int64_t b = 0; b < np; b += chunk) {
      const int64_t n = std::min(chunk, np - b);
      density_normals(model, &m.positions[size_t(b) * 3], n, &m.normals[size_t(b) * 3]);
      for (int64_t i = 0; i < n; ++i) {
        float* nrm = &m.normals[size_t(b + i) * 3];
        if (nrm[0] == 0 && nrm[1] == 0 && nrm[2] == 0) {
          const Eigen::Vector3f d = -Eigen::Map<const Eigen::Vector3f>(keep[size_t(b + i)].d).normalized();
          for (int c = 0; c < 3; ++c) nrm[c] = d[c];
        }
      }
    }
  }
  return m;
}

}  // namespace pleno
