#include "core/mesh/mesh_simplify.h"

#include <Eigen/Dense>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <queue>
#include <string>
#include <vector>

#include "core/util/error.h"

namespace pleno {

namespace {

// Symmetric 4x4 quadric: the error of point x is [x 1] Q [x 1]^T.
struct Quadric {
  double a[10] = {0, 0, 0, 0, 0, 0, 0, 0, 0, 0};  // xx xy xz xw yy yz yw zz zw ww
  void add_plane(const Eigen::Vector3d& n, double d, double w) {
    const double p[4] = {n.x(), n.y(), n.z(), d};
    int k = 0;
    for (int i = 0; i < 4; ++i)
      for (int j = i; j < 4; ++j) a[k++] += w * p[i] * p[j];
  }
  Quadric& operator+=(const Quadric& o) {
    for (int i = 0; i < 10; ++i) a[i] += o.a[i];
    return *this;
  }
  double error(const Eigen::Vector3d& x) const {
    const double v[4] = {x.x(), x.y(), x.z(), 1.0};
    double e = 0;
    int k = 0;
    for (int i = 0; i < 4; ++i)
      for (int j = i; j < 4; ++j) e += (i == j ? 1.0 : 2.0) * a[k++] * v[i] * v[j];
    return std::max(e, 0.0);
  }
  // The minimiser, when the 3x3 part is well conditioned.
  bool optimum(Eigen::Vector3d* x) const {
    Eigen::Matrix3d A;
    A << a[0], a[1], a[2], a[1], a[4], a[5], a[2], a[5], a[7];
    const Eigen::Vector3d b(a[3], a[6], a[8]);
    const double scale = A.cwiseAbs().maxCoeff();
    if (!(scale > 0)) return false;
    const Eigen::FullPivLU<Eigen::Matrix3d> lu(A / scale);
    if (lu.rank() < 3 || std::abs(lu.determinant()) < 1e-9) return false;
    *x = -lu.solve(b / scale);
    return x->allFinite();
  }
};

struct Candidate {
  double cost;
  uint32_t u, v;
  uint32_t stamp_u, stamp_v;
  bool operator<(const Candidate& o) const { return cost > o.cost; }  // min-heap
};

double now_seconds() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

}  // namespace

void compute_vertex_normals(Mesh* mesh) {
  const int64_t nv = mesh->vertex_count();
  std::vector<double> acc(size_t(nv) * 3, 0.0);
  const auto P = [&](uint32_t i) {
    return Eigen::Vector3d(mesh->positions[size_t(i) * 3], mesh->positions[size_t(i) * 3 + 1],
                           mesh->positions[size_t(i) * 3 + 2]);
  };
  for (int64_t t = 0; t < mesh->triangle_count(); ++t) {
    const uint32_t* f = &mesh->indices[size_t(t) * 3];
    const Eigen::Vector3d n = (P(f[1]) - P(f[0])).cross(P(f[2]) - P(f[0]));  // 2 * area * unit normal
    for (int c = 0; c < 3; ++c)
      for (int a = 0; a < 3; ++a) acc[size_t(f[c]) * 3 + size_t(a)] += n[a];
  }
  mesh->normals.assign(size_t(nv) * 3, 0.0f);
  for (int64_t i = 0; i < nv; ++i) {
    const Eigen::Vector3d n(acc[size_t(i) * 3], acc[size_t(i) * 3 + 1], acc[size_t(i) * 3 + 2]);
    const double len = n.norm();
    if (len > 0)
      for (int a = 0; a < 3; ++a) mesh->normals[size_t(i) * 3 + size_t(a)] = float(n[a] / len);
  }
}

Mesh simplify_mesh(const Mesh& in, const SimplifyOptions& o, SimplifyStats* stats) {
  validate_mesh(in, "simplify_mesh input");
  const double t_start = now_seconds();
  SimplifyStats local;
  SimplifyStats& st = stats ? *stats : local;
  st = SimplifyStats{};
  st.triangles_in = in.triangle_count();
  const uint32_t nv = uint32_t(in.vertex_count());
  const int64_t nt = in.triangle_count();
  if (!o.triangle_weights.empty()) {
    if (int64_t(o.triangle_weights.size()) != nt)
      throw_error("", "simplify triangle weights", "expected one per triangle (" + std::to_string(nt) + "), got " +
                                                       std::to_string(o.triangle_weights.size()));
    for (float w : o.triangle_weights)
      if (!(w > 0) || !std::isfinite(w)) throw_error("", "simplify triangle weights", "expected positive finite weights");
  }

  std::vector<Eigen::Vector3d> pos(nv);
  for (uint32_t i = 0; i < nv; ++i)
    pos[i] = Eigen::Vector3d(in.positions[size_t(i) * 3], in.positions[size_t(i) * 3 + 1], in.positions[size_t(i) * 3 + 2]);
  std::vector<uint32_t> tri(in.indices);
  std::vector<uint8_t> alive(size_t(nt), 1);
  std::vector<std::vector<uint32_t>> faces_of(nv);  // triangles around each vertex (may hold dead ones)
  std::vector<Quadric> q(nv);
  for (int64_t t = 0; t < nt; ++t) {
    const uint32_t* f = &tri[size_t(t) * 3];
    if (f[0] == f[1] || f[1] == f[2] || f[0] == f[2]) {
      alive[size_t(t)] = 0;
      continue;
    }
    for (int c = 0; c < 3; ++c) faces_of[f[c]].push_back(uint32_t(t));
    Eigen::Vector3d n = (pos[f[1]] - pos[f[0]]).cross(pos[f[2]] - pos[f[0]]);
    const double len = n.norm();
    if (!(len > 0)) continue;
    n /= len;
    Quadric k;
    k.add_plane(n, -n.dot(pos[f[0]]), 0.5 * len * (o.triangle_weights.empty() ? 1.0 : double(o.triangle_weights[size_t(t)])));
    for (int c = 0; c < 3; ++c) q[f[c]] += k;
  }
  int64_t live = std::count(alive.begin(), alive.end(), uint8_t(1));

  std::vector<uint32_t> stamp(nv, 0);
  std::vector<uint8_t> removed(nv, 0);
  std::priority_queue<Candidate> heap;

  auto place = [&](uint32_t u, uint32_t v, Eigen::Vector3d* x) {
    Quadric k = q[u];
    k += q[v];
    Eigen::Vector3d best;
    double cost;
    if (k.optimum(&best)) {
      // Keep the optimum near the edge: far-away minimisers of nearly flat quadrics are unstable.
      const double len = (pos[u] - pos[v]).norm();
      if ((best - 0.5 * (pos[u] + pos[v])).norm() > 2 * len) best = 0.5 * (pos[u] + pos[v]);
      cost = k.error(best);
    } else {
      const Eigen::Vector3d c[3] = {pos[u], pos[v], 0.5 * (pos[u] + pos[v])};
      best = c[0];
      cost = k.error(c[0]);
      for (int i = 1; i < 3; ++i)
        if (const double e = k.error(c[i]); e < cost) {
          cost = e;
          best = c[i];
        }
    }
    *x = best;
    return cost;
  };
  auto push_edge = [&](uint32_t u, uint32_t v) {
    Eigen::Vector3d x;
    const double cost = place(u, v, &x);
    heap.push(Candidate{cost, u, v, stamp[u], stamp[v]});
  };
  for (int64_t t = 0; t < nt; ++t) {
    if (!alive[size_t(t)]) continue;
    const uint32_t* f = &tri[size_t(t) * 3];
    for (int c = 0; c < 3; ++c) {
      const uint32_t a = f[c], b = f[(c + 1) % 3];
      if (a < b) push_edge(a, b);
      else {
        // The edge also appears as (b, a) in its other triangle; push it from there unless
        // this one is a boundary edge (no triangle has it the other way round).
        bool shared = false;
        for (uint32_t g : faces_of[a]) {
          const uint32_t* h = &tri[size_t(g) * 3];
          if (!alive[g] || g == uint32_t(t)) continue;
          for (int e = 0; e < 3; ++e)
            if (h[e] == a && h[(e + 2) % 3] == b) shared = true;
        }
        if (!shared) push_edge(b, a);
      }
    }
  }

  std::vector<uint32_t> ring_u, ring_v;
  auto ring = [&](uint32_t x, std::vector<uint32_t>& out) {
    out.clear();
    for (uint32_t g : faces_of[x]) {
      if (!alive[g]) continue;
      for (int c = 0; c < 3; ++c)
        if (tri[size_t(g) * 3 + size_t(c)] != x) out.push_back(tri[size_t(g) * 3 + size_t(c)]);
    }
    std::sort(out.begin(), out.end());
    out.erase(std::unique(out.begin(), out.end()), out.end());
  };

  while (live > o.target_triangles && !heap.empty()) {
    const Candidate c = heap.top();
    heap.pop();
    const uint32_t u = c.u, v = c.v;
    if (removed[u] || removed[v] || c.stamp_u != stamp[u] || c.stamp_v != stamp[v]) continue;
    if (o.max_error > 0 && c.cost > o.max_error) break;
    Eigen::Vector3d x;
    place(u, v, &x);
    // Link condition: u and v share exactly the two vertices opposite their edge.
    ring(u, ring_u);
    ring(v, ring_v);
    int common = 0, shared_faces = 0;
    for (size_t i = 0, j = 0; i < ring_u.size() && j < ring_v.size();) {
      if (ring_u[i] < ring_v[j]) ++i;
      else if (ring_u[i] > ring_v[j]) ++j;
      else {
        ++common;
        ++i;
        ++j;
      }
    }
    for (uint32_t g : faces_of[u]) {
      if (!alive[g]) continue;
      const uint32_t* f = &tri[size_t(g) * 3];
      if (f[0] == v || f[1] == v || f[2] == v) ++shared_faces;
    }
    bool ok = shared_faces >= 1 && common == shared_faces;
    // No triangle that survives may flip or collapse to a sliver.
    for (int side = 0; side < 2 && ok; ++side) {
      const uint32_t w = side == 0 ? u : v;
      for (uint32_t g : faces_of[w]) {
        if (!alive[g] || !ok) continue;
        const uint32_t* f = &tri[size_t(g) * 3];
        if ((f[0] == u || f[1] == u || f[2] == u) && (f[0] == v || f[1] == v || f[2] == v)) continue;  // removed
        Eigen::Vector3d p[3], p_new[3];
        for (int k = 0; k < 3; ++k) {
          p[k] = pos[f[k]];
          p_new[k] = f[k] == w ? x : p[k];
        }
        const Eigen::Vector3d n0 = (p[1] - p[0]).cross(p[2] - p[0]);
        const Eigen::Vector3d n1 = (p_new[1] - p_new[0]).cross(p_new[2] - p_new[0]);
        const double l0 = n0.norm(), l1 = n1.norm();
        if (!(l1 > 0) || (l0 > 0 && n0.dot(n1) < o.min_normal_cosine * l0 * l1)) ok = false;
        // Sliver: area tiny against the squared longest edge.
        const double e2 = std::max({(p_new[1] - p_new[0]).squaredNorm(), (p_new[2] - p_new[1]).squaredNorm(),
                                    (p_new[0] - p_new[2]).squaredNorm()});
        if (l1 < 1e-3 * e2) ok = false;
      }
    }
    if (!ok) {
      ++st.refused;
      continue;
    }
    // Collapse v into u at x.
    for (uint32_t g : faces_of[v]) {
      if (!alive[g]) continue;
      uint32_t* f = &tri[size_t(g) * 3];
      if (f[0] == u || f[1] == u || f[2] == u) {
        alive[g] = 0;
        --live;
        continue;
      }
      for (int k = 0; k < 3; ++k)
        if (f[k] == v) f[k] = u;
      faces_of[u].push_back(g);
    }
    std::vector<uint32_t>& fu = faces_of[u];
    fu.erase(std::remove_if(fu.begin(), fu.end(), [&](uint32_t g) { return !alive[g]; }), fu.end());
    std::sort(fu.begin(), fu.end());
    fu.erase(std::unique(fu.begin(), fu.end()), fu.end());
    faces_of[v].clear();
    faces_of[v].shrink_to_fit();
    removed[v] = 1;
    pos[u] = x;
    q[u] += q[v];
    ++stamp[u];
    ++st.collapses;
    st.max_error = std::max(st.max_error, c.cost);
    // Only u's edges changed cost; entries of v's and u's old edges are stale by their stamps.
    ring(u, ring_u);
    for (uint32_t w : ring_u) push_edge(u, w);
  }

  // Compact.
  Mesh out;
  std::vector<int64_t> remap(nv, -1);
  for (int64_t t = 0; t < nt; ++t) {
    if (!alive[size_t(t)]) continue;
    for (int c = 0; c < 3; ++c) {
      const uint32_t i = tri[size_t(t) * 3 + size_t(c)];
      if (remap[i] < 0) {
        remap[i] = int64_t(out.positions.size() / 3);
        for (int a = 0; a < 3; ++a) out.positions.push_back(float(pos[i][a]));
        if (!in.colours.empty())
          for (int a = 0; a < 3; ++a) out.colours.push_back(in.colours[size_t(i) * 3 + size_t(a)]);
      }
      out.indices.push_back(uint32_t(remap[i]));
    }
  }
  if (!in.normals.empty()) compute_vertex_normals(&out);
  st.triangles_out = out.triangle_count();
  st.seconds = now_seconds() - t_start;
  return out;
}

}  // namespace pleno
