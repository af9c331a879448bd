#include "core/export/bake.h"

#include <Eigen/Dense>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <mutex>

#include "core/export/mesh_export.h"
#include "core/mesh/mesh_simplify.h"
#include "core/nerf/evaluate.h"
#include "core/util/error.h"
#include "core/util/thread_pool.h"

namespace pleno {

namespace {

double now_seconds() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

// Outward directions in the local frame (z = normal): cos(theta) uniform in [kMinCos, 1] on a
// golden-angle spiral, so the set covers the visible hemisphere without grazing views.
constexpr float kMinCos = 0.15f;
std::vector<Eigen::Vector3f> hemisphere_directions(int k) {
  std::vector<Eigen::Vector3f> out;
  const float golden = float(M_PI * (3.0 - std::sqrt(5.0)));
  for (int i = 0; i < k; ++i) {
    const float z = k == 1 ? 1.0f : 1.0f - (1.0f - kMinCos) * float(i) / float(k - 1);
    const float r = std::sqrt(std::max(0.0f, 1 - z * z));
    out.emplace_back(r * std::cos(golden * float(i)), r * std::sin(golden * float(i)), z);
  }
  return out;
}

// An orthonormal frame whose third axis is n.
Eigen::Matrix3f frame_of(const Eigen::Vector3f& n) {
  const Eigen::Vector3f a = std::abs(n.x()) < 0.9f ? Eigen::Vector3f::UnitX() : Eigen::Vector3f::UnitY();
  const Eigen::Vector3f t = n.cross(a).normalized();
  const Eigen::Vector3f b = n.cross(t);
  Eigen::Matrix3f m;
  m.col(0) = t;
  m.col(1) = b;
  m.col(2) = n;
  return m;
}

// One texel to bake: its triangle and barycentric weights.
struct Texel {
  int32_t x, y;  // texture pixel
  int32_t triangle;
  float b1, b2;
};

// Least-squares refinement of the textures against photographs (bake.h, step 5). texel_at maps
// an atlas texel (y * S + x) to its index in diffuse / coeff (-1: not a baked texel).
void refine_textures(const BakedScene& out, const BakeOptions& o, const std::vector<int32_t>& texel_at,
                     std::vector<float>& diffuse, std::vector<std::vector<float>>& coeff, BakeStats& st,
                     const std::function<void(double)>& report) {
  const int S = out.diffuse.width;
  const int nb = view_basis_count(out.degree), U = 1 + nb;
  const size_t n_tex = diffuse.size() / 3;
  const size_t n_unk = n_tex * size_t(U) * 3;  // [texel][1 + nb][rgb]
  struct Pixel {
    int32_t tex[4];
    float w[4];
    float y[3];
  };
  const size_t V = o.refine_views.size();
  std::vector<std::vector<Pixel>> px_of(V);
  std::vector<std::vector<float>> beta_of(V);  // [pixels, nb]
  std::vector<std::vector<uint8_t>> shown_of(V);  // [triangles]: 1 where the view shows the triangle
  ThreadPool::global().parallel_for(int64_t(V), [&](int64_t v0, int64_t v1, int) {
    float basis[8], mean[8];
    for (int64_t v = v0; v < v1; ++v) {
      const BakeRefineView& view = o.refine_views[size_t(v)];
      if (view.intrinsics.model != CameraModel::kPinhole)
        throw_error("", "refine views", "only pinhole cameras can be rasterised");
      if (view.rgb.width != view.intrinsics.width || view.rgb.height != view.intrinsics.height || view.rgb.channels != 3)
        throw_error("", "refine views", "the image is not RGB of the camera's size");
      const MeshRaster r = rasterise_mesh(out.mesh, view.intrinsics, view.c2w);
      const Eigen::Vector3f eye = view.c2w.col(3).cast<float>();
      std::vector<Pixel>& px = px_of[size_t(v)];
      std::vector<float>& beta = beta_of[size_t(v)];
      std::vector<uint8_t>& shown = shown_of[size_t(v)];
      shown.assign(size_t(out.mesh.triangle_count()), 0);
      for (int y = 0; y < r.height; ++y)
        for (int x = 0; x < r.width; ++x) {
          const size_t i = size_t(y) * size_t(r.width) + size_t(x);
          const int32_t t = r.triangle[i];
          if (t < 0) continue;
          shown[size_t(t)] = 1;
          const float b[3] = {1 - r.bary[i * 2] - r.bary[i * 2 + 1], r.bary[i * 2], r.bary[i * 2 + 1]};
          Eigen::Vector2f uv(0, 0);
          Eigen::Vector3f p(0, 0, 0), n(0, 0, 0);
          for (int k = 0; k < 3; ++k) {
            const size_t w = out.mesh.indices[size_t(t) * 3 + size_t(k)];
            uv += b[k] * Eigen::Map<const Eigen::Vector2f>(&out.uvs[w * 2]);
            p += b[k] * Eigen::Map<const Eigen::Vector3f>(&out.mesh.positions[w * 3]);
            n += b[k] * Eigen::Map<const Eigen::Vector3f>(&out.mesh.normals[w * 3]);
          }
          // Bilinear texels as GL samples them (texel centres at (i + 0.5) / S).
          const float tx = uv.x() * float(S) - 0.5f, ty = uv.y() * float(S) - 0.5f;
          const int ix = int(std::floor(tx)), iy = int(std::floor(ty));
          const float fx = tx - float(ix), fy = ty - float(iy);
          Pixel q;
          bool any = false;
          for (int k = 0; k < 4; ++k) {
            const int xx = std::clamp(ix + (k & 1), 0, S - 1), yy = std::clamp(iy + (k >> 1), 0, S - 1);
            q.tex[k] = texel_at[size_t(yy) * size_t(S) + size_t(xx)];
            q.w[k] = q.tex[k] < 0 ? 0.0f : ((k & 1) ? fx : 1 - fx) * ((k >> 1) ? fy : 1 - fy);
            if (q.tex[k] < 0) q.tex[k] = 0;
            any |= q.w[k] > 0;
          }
          if (!any) continue;
          for (int a = 0; a < 3; ++a) q.y[a] = float(view.rgb.at(x, y, a)) * (1.0f / 255.0f);
          px.push_back(q);
          if (nb > 0) {
            const Eigen::Vector3f d = (p - eye).normalized();
            view_basis(out.degree, d, basis);
            view_basis_mean(out.degree, n.norm() > 0 ? Eigen::Vector3f(n.normalized()) : Eigen::Vector3f(0, 0, 0), mean);
            for (int k = 0; k < nb; ++k) beta.push_back(basis[k] - mean[k]);
          }
        }
    }
  });
  std::vector<Pixel> px;
  std::vector<float> beta;
  {
    std::vector<uint8_t> shown(size_t(out.mesh.triangle_count()), 0);
    for (const std::vector<uint8_t>& s : shown_of)
      for (size_t t = 0; t < s.size(); ++t) shown[t] |= s[t];
    st.triangles_unseen = int64_t(std::count(shown.begin(), shown.end(), uint8_t(0)));
    std::vector<std::vector<uint8_t>>().swap(shown_of);
  }
  for (size_t v = 0; v < V; ++v) {
    px.insert(px.end(), px_of[v].begin(), px_of[v].end());
    beta.insert(beta.end(), beta_of[v].begin(), beta_of[v].end());
    std::vector<Pixel>().swap(px_of[v]);
    std::vector<float>().swap(beta_of[v]);
  }
  const int64_t np = int64_t(px.size());
  st.refine_pixels = np;
  if (np == 0) return;
  // x0: step 4's values; solve (A^T A + lambda I) delta = A^T (y - A x0) for delta = x - x0.
  std::vector<float> x0(n_unk);
  for (size_t i = 0; i < n_tex; ++i)
    for (int a = 0; a < 3; ++a) {
      x0[(i * size_t(U)) * 3 + size_t(a)] = diffuse[i * 3 + size_t(a)];
      for (int k = 0; k < nb; ++k) x0[(i * size_t(U) + size_t(k + 1)) * 3 + size_t(a)] = coeff[size_t(k)][i * 3 + size_t(a)];
    }
  const int nw = ThreadPool::global().size();
  std::vector<std::vector<float>> acc(size_t(std::max(1, nw)));
  // A p per pixel (into pred, optional) and A^T (weights * that) accumulated into out_vec.
  // mode 0: out = A^T A p; mode 1: out = A^T (y - A p), and the squared residual returned.
  auto apply = [&](const std::vector<float>& pv, std::vector<float>& outv, int mode) -> double {
    std::vector<double> sq(acc.size(), 0.0);
    ThreadPool::global().parallel_for(
        np,
        [&](int64_t i0, int64_t i1, int worker) {
          std::vector<float>& g = acc[size_t(worker)];
          g.assign(n_unk, 0.0f);
          float bt[9];
          bt[0] = 1;
          for (int64_t i = i0; i < i1; ++i) {
            const Pixel& q = px[size_t(i)];
            for (int k = 0; k < nb; ++k) bt[k + 1] = beta[size_t(i) * size_t(nb) + size_t(k)];
            float pred[3] = {0, 0, 0};
            for (int j = 0; j < 4; ++j) {
              if (q.w[j] == 0) continue;
              const float* xp = &pv[size_t(q.tex[j]) * size_t(U) * 3];
              for (int u = 0; u < U; ++u) {
                const float c = q.w[j] * bt[u];
                for (int a = 0; a < 3; ++a) pred[a] += c * xp[u * 3 + a];
              }
            }
            if (mode == 1)
              for (int a = 0; a < 3; ++a) {
                pred[a] = q.y[a] - pred[a];
                sq[size_t(worker)] += double(pred[a]) * double(pred[a]);
              }
            for (int j = 0; j < 4; ++j) {
              if (q.w[j] == 0) continue;
              float* gp = &g[size_t(q.tex[j]) * size_t(U) * 3];
              for (int u = 0; u < U; ++u) {
                const float c = q.w[j] * bt[u];
                for (int a = 0; a < 3; ++a) gp[u * 3 + a] += c * pred[a];
              }
            }
          }
        },
        4096);
    outv.assign(n_unk, 0.0f);
    ThreadPool::global().parallel_for(int64_t(n_unk), [&](int64_t j0, int64_t j1, int) {
      for (const std::vector<float>& g : acc)
        if (!g.empty())
          for (int64_t j = j0; j < j1; ++j) outv[size_t(j)] += g[size_t(j)];
    }, 1 << 16);
    for (std::vector<float>& g : acc) g.clear();
    double s2 = 0;
    for (double e : sq) s2 += e;
    return s2;
  };
  // Jacobi preconditioner: the diagonal of A^T A + lambda + mu L (the same for the three channels).
  const float lambda = std::max(1e-6f, o.refine_prior);
  std::vector<float> diag(n_tex * size_t(U), lambda);
  // Smoothness: mu sum over neighbouring texel pairs of one cell (one triangle) of |x_i - x_j|^2,
  // i.e. mu L with L the pairs' graph Laplacian.
  const float mu = o.refine_smooth;
  std::vector<std::pair<int32_t, int32_t>> pairs;
  if (mu > 0) {
    const int c = std::max(1, out.atlas_cell);
    for (int y = 0; y < S; ++y)
      for (int x = 0; x < S; ++x) {
        const int32_t i = texel_at[size_t(y) * size_t(S) + size_t(x)];
        if (i < 0) continue;
        if (x + 1 < S && (x + 1) % c != 0) {
          const int32_t j = texel_at[size_t(y) * size_t(S) + size_t(x + 1)];
          if (j >= 0) pairs.emplace_back(i, j);
        }
        if (y + 1 < S && (y + 1) % c != 0) {
          const int32_t j = texel_at[size_t(y + 1) * size_t(S) + size_t(x)];
          if (j >= 0) pairs.emplace_back(i, j);
        }
      }
    for (const auto& [i, j] : pairs)
      for (int u = 0; u < U; ++u) {
        diag[size_t(i) * size_t(U) + size_t(u)] += mu;
        diag[size_t(j) * size_t(U) + size_t(u)] += mu;
      }
  }
  // outv += mu L v.
  auto add_smooth = [&](const std::vector<float>& v, std::vector<float>& outv, float scale) {
    const size_t w = size_t(U) * 3;
    for (const auto& [i, j] : pairs) {
      const float* a = &v[size_t(i) * w];
      const float* b = &v[size_t(j) * w];
      float* oa = &outv[size_t(i) * w];
      float* ob = &outv[size_t(j) * w];
      for (size_t k = 0; k < w; ++k) {
        const float d = scale * (a[k] - b[k]);
        oa[k] += d;
        ob[k] -= d;
      }
    }
  };
  for (int64_t i = 0; i < np; ++i) {
    const Pixel& q = px[size_t(i)];
    for (int j = 0; j < 4; ++j)
      for (int u = 0; u < U; ++u) {
        const float bu = u == 0 ? 1.0f : beta[size_t(i) * size_t(nb) + size_t(u - 1)];
        diag[size_t(q.tex[j]) * size_t(U) + size_t(u)] += q.w[j] * q.w[j] * bu * bu;
      }
  }
  std::vector<float> r, z(n_unk), p, Ap, delta(n_unk, 0.0f);
  const double sq0 = apply(x0, r, 1);
  st.refine_rmse_before = std::sqrt(sq0 / double(np * 3));
  add_smooth(x0, r, -mu);  // the gradient of the smoothness term at x0
  auto precondition = [&](const std::vector<float>& in, std::vector<float>& o2) {
    for (size_t j = 0; j < n_unk; ++j) o2[j] = in[j] / diag[j / 3];
  };
  auto dot = [](const std::vector<float>& a, const std::vector<float>& b) {
    double s2 = 0;
    for (size_t j = 0; j < a.size(); ++j) s2 += double(a[j]) * double(b[j]);
    return s2;
  };
  precondition(r, z);
  p = z;
  double rz = dot(r, z);
  for (int it = 0; it < o.refine_iterations && rz > 0; ++it) {
    report(double(it) / double(std::max(1, o.refine_iterations)));
    apply(p, Ap, 0);
    for (size_t j = 0; j < n_unk; ++j) Ap[j] += lambda * p[j];
    add_smooth(p, Ap, mu);
    const double pAp = dot(p, Ap);
    if (!(pAp > 0)) break;
    const float alpha = float(rz / pAp);
    for (size_t j = 0; j < n_unk; ++j) {
      delta[j] += alpha * p[j];
      r[j] -= alpha * Ap[j];
    }
    precondition(r, z);
    const double rz_new = dot(r, z);
    const float beta_cg = float(rz_new / rz);
    rz = rz_new;
    for (size_t j = 0; j < n_unk; ++j) p[j] = z[j] + beta_cg * p[j];
  }
  for (size_t j = 0; j < n_unk; ++j) x0[j] += delta[j];
  std::vector<float> unused;
  st.refine_rmse_after = std::sqrt(apply(x0, unused, 1) / double(np * 3));
  for (size_t i = 0; i < n_tex; ++i)
    for (int a = 0; a < 3; ++a) {
      diffuse[i * 3 + size_t(a)] = x0[(i * size_t(U)) * 3 + size_t(a)];
      for (int k = 0; k < nb; ++k) coeff[size_t(k)][i * 3 + size_t(a)] = x0[(i * size_t(U) + size_t(k + 1)) * 3 + size_t(a)];
    }
}

}  // namespace

MeshRaster rasterise_mesh(const Mesh& mesh, const Intrinsics& in, const Pose& c2w, float z_near) {
  MeshRaster r;
  r.width = in.width;
  r.height = in.height;
  const int W = in.width, H = in.height;
  r.triangle.assign(size_t(W) * size_t(H), -1);
  r.bary.assign(size_t(W) * size_t(H) * 2, 0.0f);
  std::vector<float> depth(size_t(W) * size_t(H), std::numeric_limits<float>::infinity());
  const Eigen::Matrix3d R = c2w.block<3, 3>(0, 0);
  const Eigen::Vector3d eye = c2w.col(3);
  const int64_t nt = mesh.triangle_count();
  for (int64_t t = 0; t < nt; ++t) {
    Eigen::Vector3d p[3];
    double sx[3], sy[3], z[3];
    bool skip = false;
    for (int k = 0; k < 3; ++k) {
      const uint32_t v = mesh.indices[size_t(t) * 3 + size_t(k)];
      p[k] = Eigen::Map<const Eigen::Vector3f>(&mesh.positions[size_t(v) * 3]).cast<double>();
      const Eigen::Vector3d c = R.transpose() * (p[k] - eye);  // OpenGL camera axes: looks along -z
      z[k] = -c.z();
      if (!(z[k] > z_near)) skip = true;
      sx[k] = in.fx * c.x() / z[k] + in.cx;
      sy[k] = in.cy - in.fy * c.y() / z[k];
    }
    if (skip) continue;
    // Front faces: counter-clockwise from outside, i.e. the face normal points towards the eye.
    if ((p[1] - p[0]).cross(p[2] - p[0]).dot(eye - p[0]) <= 0) continue;
    // Signed area in pixel coordinates (rows down), and the pixel centres inside.
    const double area = (sx[1] - sx[0]) * (sy[2] - sy[0]) - (sx[2] - sx[0]) * (sy[1] - sy[0]);
    if (area == 0 || !std::isfinite(area)) continue;
    // Twice the signed area of (a, b, p), the same number (negated) whichever way round the edge is.
    auto edge = [&](int a, int b, double px, double py) {
      const bool swap = sx[a] > sx[b] || (sx[a] == sx[b] && sy[a] > sy[b]);
      const int u = swap ? b : a, v = swap ? a : b;
      const double e = (sx[v] - sx[u]) * (py - sy[u]) - (sy[v] - sy[u]) * (px - sx[u]);
      return swap ? -e : e;
    };
    const int x0 = std::max(0, int(std::ceil(std::min({sx[0], sx[1], sx[2]}) - 0.5)));
    const int x1 = std::min(W - 1, int(std::floor(std::max({sx[0], sx[1], sx[2]}) - 0.5)));
    const int y0 = std::max(0, int(std::ceil(std::min({sy[0], sy[1], sy[2]}) - 0.5)));
    const int y1 = std::min(H - 1, int(std::floor(std::max({sy[0], sy[1], sy[2]}) - 0.5)));
    for (int y = y0; y <= y1; ++y)
      for (int x = x0; x <= x1; ++x) {
        const double px = x + 0.5, py = y + 0.5;
        // Screen-space weights of the corners: edge functions, each computed from its edge's
        // endpoints in a fixed order, so that the two triangles sharing an edge get exactly
        // opposite values there and a pixel centre on the edge is inside one or both of them
        // (with weights 1 - l1 - l2, rounding left pixel centres on shared edges uncovered: cracks
        // through which the far side showed).
        const double l0 = edge(1, 2, px, py) / area, l1 = edge(2, 0, px, py) / area, l2 = edge(0, 1, px, py) / area;
        if (l0 < 0 || l1 < 0 || l2 < 0) continue;
        // Perspective-correct: weights of 1/z.
        const double q0 = l0 / z[0], q1 = l1 / z[1], q2 = l2 / z[2], qs = q0 + q1 + q2;
        const float d = float(1 / qs);
        const size_t i = size_t(y) * size_t(W) + size_t(x);
        if (d >= depth[i]) continue;
        depth[i] = d;
        r.triangle[i] = int32_t(t);
        r.bary[i * 2] = float(q1 / qs);
        r.bary[i * 2 + 1] = float(q2 / qs);
      }
  }
  r.depth = std::move(depth);
  return r;
}

std::vector<uint8_t> seen_vertices(const Mesh& mesh, const std::vector<BakeRefineView>& views, float tolerance) {
  const int64_t nv = mesh.vertex_count();
  const bool has_normals = int64_t(mesh.normals.size()) == nv * 3;
  std::vector<uint8_t> seen(size_t(nv), 0);
  std::mutex merge;
  ThreadPool::global().parallel_for(int64_t(views.size()), [&](int64_t v0, int64_t v1, int) {
    std::vector<uint8_t> mine(size_t(nv), 0);
    for (int64_t v = v0; v < v1; ++v) {
      const BakeRefineView& view = views[size_t(v)];
      if (view.intrinsics.model != CameraModel::kPinhole) throw_error("", "views", "only pinhole cameras can be rasterised");
      const MeshRaster r = rasterise_mesh(mesh, view.intrinsics, view.c2w);
      const Intrinsics& in = view.intrinsics;
      const Eigen::Matrix3d R = view.c2w.block<3, 3>(0, 0);
      const Eigen::Vector3d eye = view.c2w.col(3);
      for (int64_t i = 0; i < nv; ++i) {
        if (mine[size_t(i)]) continue;
        const Eigen::Vector3d p = Eigen::Map<const Eigen::Vector3f>(&mesh.positions[size_t(i) * 3]).cast<double>();
        if (has_normals &&
            Eigen::Map<const Eigen::Vector3f>(&mesh.normals[size_t(i) * 3]).cast<double>().dot(eye - p) < 0)
          continue;
        const Eigen::Vector3d c = R.transpose() * (p - eye);
        const double z = -c.z();
        if (!(z > 1e-3)) continue;
        const double sx = in.fx * c.x() / z + in.cx, sy = in.cy - in.fy * c.y() / z;
        if (!(sx >= 0 && sy >= 0 && sx < in.width && sy < in.height)) continue;
        const int x = int(sx), y = int(sy);
        bool ok = false;
        for (int dy = -1; dy <= 1 && !ok; ++dy)
          for (int dx = -1; dx <= 1 && !ok; ++dx) {
            const int xx = x + dx, yy = y + dy;
            if (xx < 0 || yy < 0 || xx >= r.width || yy >= r.height) continue;
            ok = z <= double(r.depth[size_t(yy) * size_t(r.width) + size_t(xx)]) + double(tolerance);
          }
        if (ok) mine[size_t(i)] = 1;
      }
    }
    std::lock_guard<std::mutex> lock(merge);
    for (int64_t i = 0; i < nv; ++i) seen[size_t(i)] |= mine[size_t(i)];
  });
  return seen;
}

size_t add_training_views(const Dataset& data, BakeOptions* o) {
  size_t added = 0;
  for (const View& v : data.train) {
    o->cameras.push_back(v.c2w.col(3).cast<float>());
    if (o->refine_iterations <= 0 || v.intrinsics.model != CameraModel::kPinhole) continue;
    const ImageF gt = ground_truth_rgb(v, data.background);
    BakeRefineView rv;
    rv.intrinsics = v.intrinsics;
    rv.c2w = v.c2w;
    rv.rgb = ImageU8(gt.width, gt.height, 3);
    for (size_t k = 0; k < gt.data.size(); ++k) rv.rgb.data[k] = uint8_t(std::lround(std::clamp(gt.data[k], 0.0f, 1.0f) * 255.0f));
    o->refine_views.push_back(std::move(rv));
    ++added;
  }
  return added;
}

float ModelBakeSource::default_threshold() const { return default_mesh_threshold(m_model); }

Mesh ModelBakeSource::surface(int resolution, float threshold) const {
  MeshExportOptions o;
  o.resolution = resolution;
  o.threshold = threshold;
  o.colours = false;
  return export_mesh(m_model, o);
}

void ModelBakeSource::density(const float* pos, int64_t n, float* sigma) const { m_model.density_world(pos, n, sigma); }

void ModelBakeSource::radiance(const float* pos, const float* dir, int64_t n, float* rgb) const {
  const int64_t chunk = 1 << 16;
  std::vector<float> unit, sigma;
  for (int64_t b = 0; b < n; b += chunk) {
    const int64_t m = std::min(chunk, n - b);
    unit.resize(size_t(m) * 3);
    sigma.resize(size_t(m));
    for (int64_t i = 0; i < m; ++i) {
      const Eigen::Vector3f u =
          m_model.to_unit(Eigen::Map<const Eigen::Vector3f>(pos + (b + i) * 3)).cwiseMax(0.0f).cwiseMin(1.0f);
      for (int a = 0; a < 3; ++a) unit[size_t(i) * 3 + size_t(a)] = u[a];
    }
    m_model.field().forward(unit.data(), dir + b * 3, m, m_model.params().data(), sigma.data(), rgb + b * 3, false);
  }
}

int default_bake_directions(int degree) { return degree >= 2 ? 24 : 12; }

BakedScene bake(const BakeSource& src, const BakeOptions& o, BakeStats* stats) {
  if (o.resolution < 8 || o.resolution > 2048) throw_error("", "resolution", "expected 8..2048 samples");
  if (o.triangles < 1) throw_error("", "triangles", "expected at least 1");
  if (o.texture_size < 16 || o.texture_size > 8192) throw_error("", "texture size", "expected 16..8192 texels");
  if (o.degree < 0 || o.degree > 2) throw_error("", "degree", "expected 0, 1 or 2");
  const int nb = view_basis_count(o.degree);
  if (o.directions < 0 || o.directions > 256) throw_error("", "directions", "expected 1..256 (0: by degree)");
  const int directions = o.directions > 0 ? o.directions : default_bake_directions(o.degree);
  if (o.composite_samples < 0 || o.composite_samples > 64) throw_error("", "composite samples", "expected 0..64");
  if (!(o.refine_smooth >= 0) || !std::isfinite(o.refine_smooth))
    throw_error("", "refine smooth", "expected a finite number >= 0");
  if (!(o.refine_prior >= 0) || !std::isfinite(o.refine_prior))
    throw_error("", "refine prior", "expected a finite number >= 0");
  if (o.degree > 0 && directions < 2 * (nb + 1))
    throw_error("", "directions", "expected at least " + std::to_string(2 * (nb + 1)) + " for degree " +
                                      std::to_string(o.degree));
  BakeStats local;
  BakeStats& st = stats ? *stats : local;
  st = BakeStats{};
  const double t0 = now_seconds();
  auto report = [&](const std::string& stage, double f) {
    if (o.cancel && o.cancel->load()) throw BakeCancelled();
    if (o.progress) o.progress(stage, f);
  };

  // 1. Surface, and 2. simplification; with photographs, the triangles none of them sees weigh
  // little. The simplification keeps the surface's topology, and a finer grid resolves more of a
  // noisy field's tiny tunnels and handles, each of which costs triangles: a briefly trained
  // built-in scene marched at 512 had ~7,700 handles and could not go below ~92k triangles. When
  // the budget cannot be met, the surface is marched again at half the resolution (down to 32).
  st.threshold = o.threshold > 0 ? o.threshold : src.default_threshold();
  Mesh mesh;
  int resolution = o.resolution;
  for (;;) {
    report("surface", 0.0);
    const double t_surface = now_seconds();
    mesh = src.surface(resolution, st.threshold);
    remove_small_components(&mesh, o.min_component_triangles);
    st.triangles_marched = mesh.triangle_count();
    st.seconds_surface += now_seconds() - t_surface;
    if (mesh.triangle_count() == 0)
      throw Error("nothing to bake: no surface where the density exceeds " + std::to_string(st.threshold) +
                  " (the field is empty space here; train longer or lower the threshold)");
    report("simplify", 0.2);

    const double t1 = now_seconds();
    const float h_cell = float(src.box().sizes().maxCoeff() / resolution);  // one marching-cubes cell
    st.triangles_unseen_marched = 0;
    if (mesh.triangle_count() > o.triangles) {
      SimplifyOptions so;
      so.target_triangles = o.triangles;
      if (!o.refine_views.empty() && o.unseen_weight < 1) {
        report("visibility", 0.2);
        if (mesh.normals.empty()) compute_vertex_normals(&mesh);
        const std::vector<uint8_t> seen = seen_vertices(mesh, o.refine_views, 2 * h_cell);
        so.triangle_weights.assign(size_t(mesh.triangle_count()), 1.0f);
        for (int64_t t = 0; t < mesh.triangle_count(); ++t) {
          const uint32_t* f = &mesh.indices[size_t(t) * 3];
          if (!seen[f[0]] && !seen[f[1]] && !seen[f[2]]) {
            so.triangle_weights[size_t(t)] = std::max(1e-6f, o.unseen_weight);
            ++st.triangles_unseen_marched;
          }
        }
        st.seconds_visibility += now_seconds() - t1;
        report("simplify", 0.25);
      }
      mesh = simplify_mesh(mesh, so);
    } else if (mesh.normals.empty()) {
      compute_vertex_normals(&mesh);
    }
    st.seconds_simplify += now_seconds() - t1;
    if (mesh.triangle_count() <= o.triangles || resolution / 2 < 32) break;
    resolution /= 2;
  }
  st.resolution = resolution;
  const int64_t nt = mesh.triangle_count();
  st.triangles = nt;
  report("atlas", 0.3);

  // 3. Atlas: per-triangle cells; unweld so each corner has its own texture coordinate.
  const int S = o.texture_size;
  int c = S;
  while (c > 1 && int64_t(S / c) * int64_t(S / c) < nt) --c;
  if (c >= 8) c -= c % 4;  // mipmap levels 1 and 2 average one cell (BakedScene::atlas_cell)
  if (c < 2)
    throw_error("", "texture size",
                std::to_string(S) + " texels cannot hold " + std::to_string(nt) +
                    " triangles (2 x 2 texels each); use a larger texture or fewer triangles");
  st.cell = c;
  const int per_row = S / c;
  BakedScene out;
  out.box = src.box();
  out.degree = o.degree;
  out.atlas_cell = c;
  out.mesh.positions.resize(size_t(nt) * 9);
  out.mesh.normals.resize(size_t(nt) * 9);
  out.mesh.indices.resize(size_t(nt) * 3);
  out.uvs.resize(size_t(nt) * 6);
  const float corner[3][2] = {{0.5f, 0.5f}, {float(c) - 0.5f, 0.5f}, {0.5f, float(c) - 0.5f}};
  for (int64_t t = 0; t < nt; ++t) {
    const int ox = int(t % per_row) * c, oy = int(t / per_row) * c;
    for (int k = 0; k < 3; ++k) {
      const uint32_t v = mesh.indices[size_t(t) * 3 + size_t(k)];
      const size_t w = size_t(t) * 3 + size_t(k);
      for (int a = 0; a < 3; ++a) {
        out.mesh.positions[w * 3 + size_t(a)] = mesh.positions[size_t(v) * 3 + size_t(a)];
        out.mesh.normals[w * 3 + size_t(a)] = mesh.normals[size_t(v) * 3 + size_t(a)];
      }
      out.mesh.indices[w] = uint32_t(w);
      out.uvs[w * 2] = (float(ox) + corner[k][0]) / float(S);
      out.uvs[w * 2 + 1] = (float(oy) + corner[k][1]) / float(S);
    }
  }
  std::vector<Texel> texels;
  for (int64_t t = 0; t < nt; ++t) {
    const int ox = int(t % per_row) * c, oy = int(t / per_row) * c;
    for (int j = 0; j < c; ++j)
      for (int i = 0; i + j <= c && i < c; ++i) {
        float b1 = float(i) / float(c - 1), b2 = float(j) / float(c - 1);
        if (b1 + b2 > 1) {
          const float s = b1 + b2;
          b1 /= s;
          b2 /= s;
        }
        texels.push_back(Texel{ox + i, oy + j, int32_t(t), b1, b2});
      }
  }
  st.texels = int64_t(texels.size());

  // 4. Texels.
  const double t2 = now_seconds();
  out.diffuse = ImageU8(S, S, 3, 0);
  std::vector<float> diffuse(texels.size() * 3, 0.0f);              // [texels * 3]
  std::vector<std::vector<float>> coeff(static_cast<size_t>(nb));  // [nb][texels * 3]
  for (auto& v : coeff) v.assign(texels.size() * 3, 0.0f);
  const std::vector<Eigen::Vector3f> local_dirs = hemisphere_directions(directions);
  const int K = int(local_dirs.size());
  const int NS = std::max(1, o.normal_samples);
  const Eigen::AlignedBox3d box = src.box();
  const float h = float(box.sizes().maxCoeff() / resolution);  // one marching-cubes cell
  const int64_t chunk = 8192;
  std::vector<float> pos, sigma, dir, rgb, cpos, cdir, crgb, csigma;
  std::vector<Eigen::Vector3f> surf(static_cast<size_t>(chunk)), nrm(static_cast<size_t>(chunk));
  double sq_err = 0;
  int64_t n_err = 0;
  const int64_t n_tex = int64_t(texels.size());
  for (int64_t b0 = 0; b0 < n_tex; b0 += chunk) {
    report("texels", 0.3 + (o.refine_views.empty() ? 0.7 : 0.5) * double(b0) / double(n_tex));
    const int64_t n = std::min(chunk, n_tex - b0);
    // Surface point and normal of each texel; the short ray along -n.
    pos.resize(size_t(n * NS) * 3);
    sigma.resize(size_t(n * NS));
    for (int64_t i = 0; i < n; ++i) {
      const Texel& tx = texels[size_t(b0 + i)];
      const float b[3] = {1 - tx.b1 - tx.b2, tx.b1, tx.b2};
      Eigen::Vector3f p(0, 0, 0), nn(0, 0, 0);
      for (int k = 0; k < 3; ++k) {
        const size_t w = size_t(tx.triangle) * 3 + size_t(k);
        p += b[k] * Eigen::Map<const Eigen::Vector3f>(&out.mesh.positions[w * 3]);
        nn += b[k] * Eigen::Map<const Eigen::Vector3f>(&out.mesh.normals[w * 3]);
      }
      if (!(nn.norm() > 1e-12f)) {
        const size_t w = size_t(tx.triangle) * 3;
        const Eigen::Vector3f a = Eigen::Map<const Eigen::Vector3f>(&out.mesh.positions[w * 3]);
        const Eigen::Vector3f e1 = Eigen::Map<const Eigen::Vector3f>(&out.mesh.positions[(w + 1) * 3]) - a;
        const Eigen::Vector3f e2 = Eigen::Map<const Eigen::Vector3f>(&out.mesh.positions[(w + 2) * 3]) - a;
        nn = e1.cross(e2);
        if (!(nn.norm() > 0)) nn = Eigen::Vector3f::UnitZ();
      }
      nn.normalize();
      surf[size_t(i)] = p;
      nrm[size_t(i)] = nn;
      for (int s = 0; s < NS; ++s) {
        const Eigen::Vector3f q = p + nn * (2 * h - (float(s) + 0.5f) * 4 * h / float(NS));
        for (int a = 0; a < 3; ++a) pos[size_t(i * NS + s) * 3 + size_t(a)] = q[a];
      }
    }
    src.density(pos.data(), n * NS, sigma.data());
    const float dt = 4 * h / float(NS);
    for (int64_t i = 0; i < n; ++i) {
      double T = 1, wsum = 0;
      Eigen::Vector3d acc(0, 0, 0);
      for (int s = 0; s < NS; ++s) {
        const double alpha = -std::expm1(-double(std::max(0.0f, sigma[size_t(i * NS + s)])) * dt);
        const double w = T * alpha;
        acc += w * Eigen::Map<const Eigen::Vector3f>(&pos[size_t(i * NS + s) * 3]).cast<double>();
        wsum += w;
        T *= 1 - alpha;
      }
      if (wsum > 1e-3) surf[size_t(i)] = (acc / wsum).cast<float>();
    }
    // The field's colour from K directions at each surface point.
    pos.resize(size_t(n * K) * 3);
    dir.resize(size_t(n * K) * 3);
    rgb.resize(size_t(n * K) * 3);
    std::vector<Eigen::Vector3f> seen;
    for (int64_t i = 0; i < n; ++i) {
      const Eigen::Matrix3f f = frame_of(nrm[size_t(i)]);
      // With cameras: the directions from those that face the surface (K of them, spread over the
      // list, repeated when fewer), so the fit follows what training saw.
      seen.clear();
      for (const Eigen::Vector3f& cam : o.cameras) {
        const Eigen::Vector3f d = (surf[size_t(i)] - cam).normalized();
        if (-d.dot(nrm[size_t(i)]) >= kMinCos) seen.push_back(d);
      }
      const uint64_t offset = uint64_t(b0 + i) * 0x9E3779B97F4A7C15ull >> 40;
      for (int k = 0; k < K; ++k) {
        Eigen::Vector3f d;
        if (seen.empty()) {
          d = -(f * local_dirs[size_t(k)]);
        } else {
          const uint64_t m = seen.size();
          const uint64_t step = m >= uint64_t(K) ? uint64_t(k) * m / uint64_t(K) : uint64_t(k);
          d = seen[size_t((offset + step) % m)];
        }
        for (int a = 0; a < 3; ++a) {
          pos[size_t(i * K + k) * 3 + size_t(a)] = surf[size_t(i)][a];
          dir[size_t(i * K + k) * 3 + size_t(a)] = d[a];
        }
      }
    }
    if (o.composite_samples <= 0) {
      src.radiance(pos.data(), dir.data(), n * K, rgb.data());
    } else {
      // Along each ray: N samples over [-2h, 2h] around the surface point, composited front to
      // back (the ray arrives from the eye, direction d) and normalised by their opacity; the
      // centre sample's radiance where they are nearly transparent.
      const int N = o.composite_samples;
      const float dt_c = 4 * h / float(N);
      const int64_t m = n * K * N;
      cpos.resize(size_t(m) * 3);
      cdir.resize(size_t(m) * 3);
      crgb.resize(size_t(m) * 3);
      csigma.resize(size_t(m));
      for (int64_t r = 0; r < n * K; ++r)
        for (int q = 0; q < N; ++q) {
          const float t = -2 * h + (float(q) + 0.5f) * dt_c;
          for (int a = 0; a < 3; ++a) {
            cpos[size_t(r * N + q) * 3 + size_t(a)] = pos[size_t(r) * 3 + size_t(a)] + t * dir[size_t(r) * 3 + size_t(a)];
            cdir[size_t(r * N + q) * 3 + size_t(a)] = dir[size_t(r) * 3 + size_t(a)];
          }
        }
      src.density(cpos.data(), m, csigma.data());
      src.radiance(cpos.data(), cdir.data(), m, crgb.data());
      for (int64_t r = 0; r < n * K; ++r) {
        double T = 1, wsum = 0;
        Eigen::Vector3d acc(0, 0, 0);
        for (int q = 0; q < N; ++q) {
          const double alpha = -std::expm1(-double(std::max(0.0f, csigma[size_t(r * N + q)])) * dt_c);
          const double w = T * alpha;
          acc += w * Eigen::Map<const Eigen::Vector3f>(&crgb[size_t(r * N + q) * 3]).cast<double>();
          wsum += w;
          T *= 1 - alpha;
        }
        const Eigen::Vector3f col = wsum > 0.05 ? Eigen::Vector3f((acc / wsum).cast<float>())
                                              : Eigen::Map<const Eigen::Vector3f>(&crgb[size_t(r * N + N / 2) * 3]);
        for (int a = 0; a < 3; ++a) rgb[size_t(r) * 3 + size_t(a)] = col[a];
      }
    }
    // Least squares per texel: colour = c0 + sum_k c_k (B_k(d) - mean_k(n)).
    std::vector<double> err_part(size_t(ThreadPool::global().size() + 1), 0.0);
    ThreadPool::global().parallel_for(
        n,
        [&](int64_t i0, int64_t i1, int worker) {
          Eigen::MatrixXf A(K, nb + 1), Y(K, 3);
          float basis[8], mean[8];
          for (int64_t i = i0; i < i1; ++i) {
            view_basis_mean(o.degree, nrm[size_t(i)], mean);
            for (int k = 0; k < K; ++k) {
              const Eigen::Vector3f d = Eigen::Map<const Eigen::Vector3f>(&dir[size_t(i * K + k) * 3]);
              view_basis(o.degree, d, basis);
              A(k, 0) = 1;
              for (int q = 0; q < nb; ++q) A(k, q + 1) = basis[q] - mean[q];
              for (int a = 0; a < 3; ++a) Y(k, a) = rgb[size_t(i * K + k) * 3 + size_t(a)];
            }
            Eigen::MatrixXf X;
            if (nb == 0) {
              X = Y.colwise().mean();
            } else {
              Eigen::MatrixXf AtA = A.transpose() * A;
              for (int q = 1; q <= nb; ++q) AtA(q, q) += 1e-3f * float(K);
              X = AtA.ldlt().solve(A.transpose() * Y);
            }
            err_part[size_t(worker)] += double((A * X - Y).squaredNorm());
            for (int a = 0; a < 3; ++a) diffuse[size_t(b0 + i) * 3 + size_t(a)] = X(0, a);
            for (int q = 0; q < nb; ++q)
              for (int a = 0; a < 3; ++a) coeff[size_t(q)][size_t(b0 + i) * 3 + size_t(a)] = X(q + 1, a);
          }
        },
        64);
    for (double e : err_part) sq_err += e;
    n_err += n * K * 3;
  }
  st.fit_rmse = n_err > 0 ? std::sqrt(sq_err / double(n_err)) : 0;
  st.seconds_texels = now_seconds() - t2;

  // 5. Refinement against the photographs.
  if (!o.refine_views.empty()) {
    const double t3 = now_seconds();
    report("refine", 0.8);
    std::vector<int32_t> texel_at(size_t(S) * size_t(S), -1);
    for (size_t i = 0; i < texels.size(); ++i) texel_at[size_t(texels[i].y) * size_t(S) + size_t(texels[i].x)] = int32_t(i);
    refine_textures(out, o, texel_at, diffuse, coeff, st, [&](double f) { report("refine", 0.8 + 0.2 * f); });
    st.seconds_refine = now_seconds() - t3;
  }
  for (int64_t i = 0; i < n_tex; ++i)
    for (int a = 0; a < 3; ++a)
      out.diffuse.at(texels[size_t(i)].x, texels[size_t(i)].y, a) =
          uint8_t(std::lround(std::clamp(diffuse[size_t(i) * 3 + size_t(a)], 0.0f, 1.0f) * 255.0f));
  // Quantise each view coefficient with its own scale: the 99.9th percentile of its magnitude
  // (a few ill-posed texels must not cost everyone's precision).
  for (int q = 0; q < nb; ++q) {
    std::vector<float> mag(coeff[size_t(q)].size());
    for (size_t i = 0; i < mag.size(); ++i) mag[i] = std::abs(coeff[size_t(q)][i]);
    float scale = 0;
    if (!mag.empty()) {
      const size_t at = std::min(mag.size() - 1, size_t(double(mag.size()) * 0.999));
      std::nth_element(mag.begin(), mag.begin() + std::ptrdiff_t(at), mag.end());
      scale = mag[at];
    }
    ImageU8 img(S, S, 3, 128);
    for (int64_t i = 0; i < n_tex; ++i)
      for (int a = 0; a < 3; ++a)
        img.at(texels[size_t(i)].x, texels[size_t(i)].y, a) = encode_view_term(coeff[size_t(q)][size_t(i) * 3 + size_t(a)], scale);
    out.view_terms.push_back(std::move(img));
    out.view_scales.push_back(scale);
  }
  // The cell's unbaked half, texels (i, j) with i + j > c: the mirror image (c-1-j, c-1-i) across
  // the hypotenuse, which is baked (its i + j is at most c - 3).
  auto mirror_fill = [&](ImageU8& img) {
    for (int64_t t = 0; t < nt; ++t) {
      const int ox = int(t % per_row) * c, oy = int(t / per_row) * c;
      for (int j = 0; j < c; ++j)
        for (int i = std::max(0, c + 1 - j); i < c; ++i)
          for (int a = 0; a < img.channels; ++a) img.at(ox + i, oy + j, a) = img.at(ox + c - 1 - j, oy + c - 1 - i, a);
    }
  };
  mirror_fill(out.diffuse);
  for (ImageU8& img : out.view_terms) mirror_fill(img);
  st.seconds_total = now_seconds() - t0;
  report("done", 1.0);
  return out;
}

}  // namespace pleno
