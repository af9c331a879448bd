#include "core/mesh/mesh_simplify.h"

#include <Eigen/Dense>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <string>
#include <vector>

#include "core/util/error.h"
#include "core/util/thread_pool.h"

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
  // The minimiser, when the 3x3 part is well conditioned (by the adjugate: a pivoting LU per
  // candidate cost more than the rest of its evaluation).
  bool optimum(Eigen::Vector3d* x) const {
    const double scale = std::max({std::abs(a[0]), std::abs(a[1]), std::abs(a[2]), std::abs(a[4]), std::abs(a[5]),
                                   std::abs(a[7])});
    if (!(scale > 0)) return false;
    const double s = 1.0 / scale;
    const double m00 = a[0] * s, m01 = a[1] * s, m02 = a[2] * s, m11 = a[4] * s, m12 = a[5] * s, m22 = a[7] * s;
    const double c00 = m11 * m22 - m12 * m12, c01 = m02 * m12 - m01 * m22, c02 = m01 * m12 - m02 * m11;
    const double det = m00 * c00 + m01 * c01 + m02 * c02;
    if (!(std::abs(det) >= 1e-9)) return false;
    const double c11 = m00 * m22 - m02 * m02, c12 = m01 * m02 - m00 * m12, c22 = m00 * m11 - m01 * m01;
    const double b0 = a[3] * s, b1 = a[6] * s, b2 = a[8] * s;
    const double inv = -1.0 / det;
    *x = Eigen::Vector3d((c00 * b0 + c01 * b1 + c02 * b2) * inv, (c01 * b0 + c11 * b1 + c12 * b2) * inv,
                         (c02 * b0 + c12 * b1 + c22 * b2) * inv);
    return x->allFinite();
  }
};

struct Edge {
  uint32_t u, v;  // u < v, except for a boundary edge (its one triangle's order)
  double cost = 0;
  Eigen::Vector3d x;  // where the collapse puts the merged vertex
};

// The collapse of edge (u, v): the merged vertex's place and its quadric error.
double place(const std::vector<Quadric>& q, const std::vector<Eigen::Vector3d>& pos, uint32_t u, uint32_t v,
             Eigen::Vector3d* x) {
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
}

// Whether v may collapse into u at x: the link condition (u and v share exactly the vertices
// opposite their edge, so no two sheets join), and no surviving triangle flips or becomes a
// sliver. faces[first[i] .. first[i + 1]) are vertex i's triangles.
bool collapse_allowed(uint32_t u, uint32_t v, const Eigen::Vector3d& x, const std::vector<uint32_t>& tri,
                      const std::vector<uint32_t>& first, const std::vector<uint32_t>& faces,
                      const std::vector<Eigen::Vector3d>& pos, double min_normal_cosine, std::vector<uint32_t>& ring_u,
                      std::vector<uint32_t>& ring_v) {
  const auto ring = [&](uint32_t w, std::vector<uint32_t>& out) {
    out.clear();
    for (uint32_t i = first[w]; i < first[w + 1]; ++i) {
      const uint32_t* f = &tri[size_t(faces[i]) * 3];
      if (f[0] == f[1]) continue;  // removed earlier in this pass
      for (int c = 0; c < 3; ++c)
        if (f[c] != w) out.push_back(f[c]);
    }
    std::sort(out.begin(), out.end());
    out.erase(std::unique(out.begin(), out.end()), out.end());
  };
  ring(u, ring_u);
  ring(v, ring_v);
  int common = 0, shared_faces = 0;
  uint32_t opposite[2] = {0, 0};
  for (size_t i = 0, j = 0; i < ring_u.size() && j < ring_v.size();) {
    if (ring_u[i] < ring_v[j]) ++i;
    else if (ring_u[i] > ring_v[j]) ++j;
    else {
      if (common < 2) opposite[common] = ring_u[i];
      ++common;
      ++i;
      ++j;
    }
  }
  for (uint32_t i = first[u]; i < first[u + 1]; ++i) {
    const uint32_t* f = &tri[size_t(faces[i]) * 3];
    if (f[0] != f[1] && (f[0] == v || f[1] == v || f[2] == v)) ++shared_faces;
  }
  if (shared_faces < 1 || common != shared_faces) return false;
  // The link's edges too: u and v must not both form a triangle with the two opposite vertices
  // (as in a tetrahedron, which would fold into two coincident triangles).
  if (common == 2) {
    const auto has_triangle_with_opposite = [&](uint32_t w) {
      for (uint32_t i = first[w]; i < first[w + 1]; ++i) {
        const uint32_t* f = &tri[size_t(faces[i]) * 3];
        const auto has = [&](uint32_t y) { return f[0] == y || f[1] == y || f[2] == y; };
        if (f[0] != f[1] && has(opposite[0]) && has(opposite[1])) return true;
      }
      return false;
    };
    if (has_triangle_with_opposite(u) && has_triangle_with_opposite(v)) return false;
  }
  for (const uint32_t w : {u, v}) {
    for (uint32_t i = first[w]; i < first[w + 1]; ++i) {
      const uint32_t* f = &tri[size_t(faces[i]) * 3];
      if (f[0] == f[1]) continue;  // removed earlier in this pass
      if ((f[0] == u || f[1] == u || f[2] == u) && (f[0] == v || f[1] == v || f[2] == v)) continue;  // removed
      Eigen::Vector3d p[3], p_new[3];
      for (int k = 0; k < 3; ++k) {
        p[k] = pos[f[k]];
        p_new[k] = f[k] == w ? x : p[k];
      }
      const Eigen::Vector3d n0 = (p[1] - p[0]).cross(p[2] - p[0]);
      const Eigen::Vector3d n1 = (p_new[1] - p_new[0]).cross(p_new[2] - p_new[0]);
      const double l0 = n0.norm(), l1 = n1.norm();
      if (!(l1 > 0) || (l0 > 0 && n0.dot(n1) < min_normal_cosine * l0 * l1)) return false;
      // Sliver: area tiny against the squared longest edge.
      const double e2 = std::max({(p_new[1] - p_new[0]).squaredNorm(), (p_new[2] - p_new[1]).squaredNorm(),
                                  (p_new[0] - p_new[2]).squaredNorm()});
      if (l1 < 1e-3 * e2) return false;
    }
  }
  return true;
}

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
  const int64_t nt_in = in.triangle_count();
  if (!o.triangle_weights.empty()) {
    if (int64_t(o.triangle_weights.size()) != nt_in)
      throw_error("", "simplify triangle weights", "expected one per triangle (" + std::to_string(nt_in) + "), got " +
                                                       std::to_string(o.triangle_weights.size()));
    for (float w : o.triangle_weights)
      if (!(w > 0) || !std::isfinite(w)) throw_error("", "simplify triangle weights", "expected positive finite weights");
  }
  ThreadPool& pool = o.pool ? *o.pool : ThreadPool::global();

  std::vector<Eigen::Vector3d> pos(nv);
  for (uint32_t i = 0; i < nv; ++i)
    pos[i] = Eigen::Vector3d(in.positions[size_t(i) * 3], in.positions[size_t(i) * 3 + 1], in.positions[size_t(i) * 3 + 2]);
  // The live triangles (degenerate input triangles dropped), in input order; compacted every pass.
  std::vector<uint32_t> tri;
  tri.reserve(in.indices.size());
  std::vector<Quadric> q(nv);
  for (int64_t t = 0; t < nt_in; ++t) {
    const uint32_t* f = &in.indices[size_t(t) * 3];
    if (f[0] == f[1] || f[1] == f[2] || f[0] == f[2]) continue;
    tri.insert(tri.end(), f, f + 3);
    Eigen::Vector3d n = (pos[f[1]] - pos[f[0]]).cross(pos[f[2]] - pos[f[0]]);
    const double len = n.norm();
    if (!(len > 0)) continue;
    n /= len;
    Quadric k;
    k.add_plane(n, -n.dot(pos[f[0]]), 0.5 * len * (o.triangle_weights.empty() ? 1.0 : double(o.triangle_weights[size_t(t)])));
    for (int c = 0; c < 3; ++c) q[f[c]] += k;
  }

  // Passes: every edge's collapse cost (in parallel), then the cheapest collapses in order of
  // cost, each checked (link condition, flips) against the mesh as it is at that moment. A
  // collapse locks its two vertices for the rest of the pass: the costs of their edges are stale
  // and u's adjacency (flat arrays, built once a pass) lacks v's triangles. Every other edge's
  // cost is exact (its quadrics and ends did not move) and its vertices' triangle lists are whole
  // (a collapse only renames v to u in them, or empties a triangle, which the checks skip), so a
  // pass takes the same collapses as Garland-Heckbert's one global priority queue would, except
  // that edges of a vertex just merged wait for the next pass, re-costed. That queue (~10 million
  // stale heap entries whose cache misses dominated, one Eigen LU per push) was 450 s of a
  // 512-resolution bake under load. Everything is a pure function of the pass's mesh, ties
  // broken by edge index: the result does not depend on the thread count.
  std::vector<uint32_t> first(size_t(nv) + 1), faces;  // per vertex, its live triangles (CSR)
  std::vector<Edge> edges;
  std::vector<std::vector<Edge>> edges_of_thread(size_t(pool.size()));
  std::vector<std::pair<double, uint32_t>> order;
  std::vector<uint32_t> ring_u, ring_v;
  std::vector<uint32_t> locked(nv, 0);  // pass number that locked the vertex
  uint32_t pass = 0;
  int64_t refused_last = 0;
  int64_t live = int64_t(tri.size() / 3);
  while (live > o.target_triangles) {
    ++pass;
    const int64_t nt = int64_t(tri.size() / 3);
    std::fill(first.begin(), first.end(), 0u);
    for (uint32_t i : tri) ++first[size_t(i) + 1];
    for (uint32_t i = 0; i < nv; ++i) first[size_t(i) + 1] += first[i];
    faces.resize(tri.size());
    {
      std::vector<uint32_t> fill(first.begin(), first.end() - 1);
      for (int64_t t = 0; t < nt; ++t)
        for (int c = 0; c < 3; ++c) faces[fill[tri[size_t(t) * 3 + size_t(c)]]++] = uint32_t(t);
    }
    const auto faces_of = [&](uint32_t x) {
      return std::pair<const uint32_t*, const uint32_t*>(faces.data() + first[x], faces.data() + first[x + 1]);
    };
    // Each edge once: from the triangle that has it as a -> b with a < b, or from its only triangle
    // (a boundary edge). Per-thread lists concatenated in thread order keep triangle order. They
    // are emptied here, not in the workers: parallel_for calls no worker whose share is empty
    // (fewer triangles than a share of 256 for each thread), and its list of the last pass would
    // otherwise come back.
    for (std::vector<Edge>& e : edges_of_thread) e.clear();
    pool.parallel_for(
        nt,
        [&](int64_t t0, int64_t t1, int th) {
          std::vector<Edge>& out = edges_of_thread[size_t(th)];
          for (int64_t t = t0; t < t1; ++t) {
            const uint32_t* f = &tri[size_t(t) * 3];
            for (int c = 0; c < 3; ++c) {
              const uint32_t a = f[c], b = f[(c + 1) % 3];
              if (a < b) {
                out.push_back(Edge{a, b, 0.0, Eigen::Vector3d::Zero()});
                continue;
              }
              bool shared = false;
              for (auto [g, e] = faces_of(a); g != e && !shared; ++g) {
                const uint32_t* h = &tri[size_t(*g) * 3];
                for (int k = 0; k < 3; ++k)
                  if (h[k] == a && h[(k + 2) % 3] == b) shared = true;
              }
              if (!shared) out.push_back(Edge{b, a, 0.0, Eigen::Vector3d::Zero()});
            }
          }
        },
        256);
    edges.clear();
    for (const std::vector<Edge>& e : edges_of_thread) edges.insert(edges.end(), e.begin(), e.end());
    const int64_t ne = int64_t(edges.size());
    pool.parallel_for(
        ne, [&](int64_t e0, int64_t e1, int) {
          for (int64_t i = e0; i < e1; ++i) edges[size_t(i)].cost = place(q, pos, edges[size_t(i)].u, edges[size_t(i)].v, &edges[size_t(i)].x);
        },
        1024);
    // The candidates: the cheapest edges within max_error, as many as the collapses still needed
    // (each removes two triangles of a closed mesh) plus as many as the last pass refused (so that
    // a run of refused cheap edges cannot stall the passes).
    order.clear();
    for (int64_t i = 0; i < ne; ++i)
      if (!(o.max_error > 0) || edges[size_t(i)].cost <= o.max_error) order.emplace_back(edges[size_t(i)].cost, uint32_t(i));
    const size_t k =
        std::min(order.size(), size_t(std::max<int64_t>(1, (live - o.target_triangles + 1) / 2 + refused_last)));
    if (k == 0) break;
    const bool all_candidates = k == order.size();
    std::nth_element(order.begin(), order.begin() + int64_t(k) - 1, order.end());  // (cost, index): a total order
    order.resize(k);
    std::sort(order.begin(), order.end());
    int64_t done = 0;
    refused_last = 0;
    for (size_t i = 0; i < k && live > o.target_triangles; ++i) {
      const Edge& e = edges[order[i].second];
      const uint32_t u = e.u, v = e.v;
      if (locked[u] == pass || locked[v] == pass) continue;
      // Checked here, serially, rather than for all candidates in parallel up front: most
      // candidates of a pass are skipped by a lock, and checking them cost more than the rest.
      if (!collapse_allowed(u, v, e.x, tri, first, faces, pos, o.min_normal_cosine, ring_u, ring_v)) {
        ++st.refused;
        ++refused_last;
        continue;
      }
      // Collapse v into u at x: the triangles with both go, v's others take u.
      locked[u] = locked[v] = pass;
      for (auto [g, end] = faces_of(v); g != end; ++g) {
        uint32_t* f = &tri[size_t(*g) * 3];
        if (f[0] == f[1]) continue;
        if (f[0] == u || f[1] == u || f[2] == u) {
          f[0] = f[1] = f[2] = u;  // dead: dropped when the pass compacts
          --live;
          continue;
        }
        for (int c = 0; c < 3; ++c)
          if (f[c] == v) f[c] = u;
      }
      pos[u] = e.x;
      q[u] += q[v];
      ++st.collapses;
      ++done;
      st.max_error = std::max(st.max_error, e.cost);
    }
    size_t w = 0;
    for (size_t t = 0; t < tri.size(); t += 3)
      if (tri[t] != tri[t + 1]) {
        for (int c = 0; c < 3; ++c) tri[w + size_t(c)] = tri[t + size_t(c)];
        w += 3;
      }
    tri.resize(w);
    if (done == 0 && all_candidates) break;  // every edge within max_error refused
  }
  st.passes = int(pass);

  // Compact.
  Mesh out;
  std::vector<int64_t> remap(nv, -1);
  for (uint32_t i : tri) {
    if (remap[i] < 0) {
      remap[i] = int64_t(out.positions.size() / 3);
      for (int a = 0; a < 3; ++a) out.positions.push_back(float(pos[i][a]));
      if (!in.colours.empty())
        for (int a = 0; a < 3; ++a) out.colours.push_back(in.colours[size_t(i) * 3 + size_t(a)]);
    }
    out.indices.push_back(uint32_t(remap[i]));
  }
  if (!in.normals.empty()) compute_vertex_normals(&out);
  st.triangles_out = out.triangle_count();
  st.seconds = now_seconds() - t_start;
  return out;
}

}  // namespace pleno
