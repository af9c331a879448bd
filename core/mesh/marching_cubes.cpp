#include "core/mesh/marching_cubes.h"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "core/util/error.h"
#include "core/util/thread_pool.h"

namespace pleno {

// ---- the triangulation table ----
//
// Built once from first principles rather than transcribed: for every configuration, each cube
// face contributes contour segments between its cut edges (the ambiguous diagonal face separates
// its inside corners), the segments are oriented so that the inside lies on their right seen
// from outside the cube, chained into closed loops (the boundary of the surface patch in this
// cube) and each loop is triangulated by the minimum-weight triangulation that avoids diagonals
// lying in a cube face (such a diagonal could coincide with one of the neighbouring cube's).

namespace {

constexpr uint32_t kNone = std::numeric_limits<uint32_t>::max();

int corner_bit(int c, int axis) {
  return (c >> axis) & 1;
}

struct EdgeDef {
  int a = 0, b = 0;  // corners, a < b, differing in bit `axis`
  int axis = 0;
};

std::array<EdgeDef, 12> make_edges() {
  std::array<EdgeDef, 12> e{};
  for (int axis = 0; axis < 3; ++axis) {
    int k = 0;
    for (int c = 0; c < 8; ++c)
      if (!corner_bit(c, axis)) e[size_t(axis * 4 + k++)] = EdgeDef{c, c | (1 << axis), axis};
  }
  return e;
}

const std::array<EdgeDef, 12> kEdges = make_edges();

int edge_between(int c1, int c2) {
  for (int e = 0; e < 12; ++e)
    if ((kEdges[size_t(e)].a == c1 && kEdges[size_t(e)].b == c2) ||
        (kEdges[size_t(e)].a == c2 && kEdges[size_t(e)].b == c1))
      return e;
  throw std::logic_error("marching cubes: corners not adjacent");
}

using V3 = std::array<double, 3>;
V3 corner_pos(int c) {
  return {double(c & 1), double((c >> 1) & 1), double((c >> 2) & 1)};
}
V3 edge_mid(int e) {
  const V3 a = corner_pos(kEdges[size_t(e)].a), b = corner_pos(kEdges[size_t(e)].b);
  return {0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1]), 0.5 * (a[2] + b[2])};
}
V3 sub(const V3& a, const V3& b) {
  return {a[0] - b[0], a[1] - b[1], a[2] - b[2]};
}
V3 cross(const V3& a, const V3& b) {
  return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}
double dot(const V3& a, const V3& b) {
  return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

bool edges_share_face(int e1, int e2) {
  const int c[4] = {kEdges[size_t(e1)].a, kEdges[size_t(e1)].b, kEdges[size_t(e2)].a, kEdges[size_t(e2)].b};
  for (int axis = 0; axis < 3; ++axis) {
    const int bit = corner_bit(c[0], axis);
    if (corner_bit(c[1], axis) == bit && corner_bit(c[2], axis) == bit && corner_bit(c[3], axis) == bit) return true;
  }
  return false;
}

// Minimum-weight triangulation of a loop of edge ids (orientation kept).
void triangulate_loop(const std::vector<int>& loop, std::vector<uint8_t>* out) {
  const int n = int(loop.size());
  if (n < 3) throw std::logic_error("marching cubes: loop shorter than 3");
  auto weight = [&](int i, int j) {
    if (j == i + 1 || (i == 0 && j == n - 1)) return 0.0;  // a side of the loop
    const int a = loop[size_t(i)], b = loop[size_t(j)];
    const V3 d = sub(edge_mid(a), edge_mid(b));
    return std::sqrt(dot(d, d)) + (edges_share_face(a, b) ? 1000.0 : 0.0);
  };
  std::vector<double> best(size_t(n * n), 0.0);
  std::vector<int> split(size_t(n * n), -1);
  for (int len = 2; len < n; ++len)
    for (int i = 0; i + len < n; ++i) {
      const int j = i + len;
      double b = std::numeric_limits<double>::infinity();
      for (int k = i + 1; k < j; ++k) {
        const double w = best[size_t(i * n + k)] + best[size_t(k * n + j)] + weight(i, k) + weight(k, j);
        if (w < b) {
          b = w;
          split[size_t(i * n + j)] = k;
        }
      }
      best[size_t(i * n + j)] = b;
    }
  std::vector<std::pair<int, int>> stack{{0, n - 1}};
  while (!stack.empty()) {
    auto [i, j] = stack.back();
    stack.pop_back();
    if (j - i < 2) continue;
    const int k = split[size_t(i * n + j)];
    out->push_back(uint8_t(loop[size_t(i)]));
    out->push_back(uint8_t(loop[size_t(k)]));
    out->push_back(uint8_t(loop[size_t(j)]));
    stack.push_back({i, k});
    stack.push_back({k, j});
  }
}

std::vector<uint8_t> build_config(int config) {
  auto inside = [&](int c) { return corner_bit(config, c) != 0; };
  int next[12];
  std::fill(next, next + 12, -1);
  int prev_count[12] = {0};
  for (int axis = 0; axis < 3; ++axis)
    for (int side = 0; side < 2; ++side) {
      const int u = (axis + 1) % 3, v = (axis + 2) % 3;
      int q[4];
      const int uv[4][2] = {{0, 0}, {1, 0}, {1, 1}, {0, 1}};
      for (int i = 0; i < 4; ++i) q[i] = (side << axis) | (uv[i][0] << u) | (uv[i][1] << v);
      int E[4];  // E[i] between q[i] and q[i + 1]
      for (int i = 0; i < 4; ++i) E[i] = edge_between(q[i], q[(i + 1) % 4]);
      bool in[4];
      int count = 0;
      for (int i = 0; i < 4; ++i) count += (in[i] = inside(q[i]));
      std::vector<std::pair<int, int>> segs;
      if (count == 1 || count == 3) {
        // Cut off the odd corner.
        for (int i = 0; i < 4; ++i)
          if (in[i] == (count == 1)) segs.push_back({E[(i + 3) % 4], E[i]});
      } else if (count == 2) {
        for (int i = 0; i < 4; ++i) {
          if (in[i] && in[(i + 1) % 4]) segs.push_back({E[(i + 3) % 4], E[(i + 1) % 4]});  // adjacent
          if (in[i] && in[(i + 2) % 4] && !in[(i + 1) % 4])
            segs.push_back({E[(i + 3) % 4], E[i]});  // diagonal: separate the inside corners
        }
      }
      V3 normal{0, 0, 0};
      normal[size_t(axis)] = side ? 1.0 : -1.0;
      for (auto [ea, eb] : segs) {
        const V3 p = edge_mid(ea), q2 = edge_mid(eb);
        const int c = inside(kEdges[size_t(ea)].a) ? kEdges[size_t(ea)].a : kEdges[size_t(ea)].b;
        const V3 m{0.5 * (p[0] + q2[0]), 0.5 * (p[1] + q2[1]), 0.5 * (p[2] + q2[2])};
        // Inside on the right seen from outside the cube: (c - m) . (d x n) > 0.
        if (dot(sub(corner_pos(c), m), cross(sub(q2, p), normal)) < 0) std::swap(ea, eb);
        if (next[ea] != -1) throw std::logic_error("marching cubes: edge leaves twice");
        next[ea] = eb;
        ++prev_count[eb];
      }
    }
  std::vector<uint8_t> tris;
  bool visited[12] = {false};
  for (int e = 0; e < 12; ++e) {
    if (next[e] < 0 && prev_count[e] > 0) throw std::logic_error("marching cubes: open contour");
    if (next[e] < 0 || visited[e]) continue;
    if (prev_count[e] != 1) throw std::logic_error("marching cubes: edge entered twice");
    std::vector<int> loop;
    for (int x = e; !visited[x]; x = next[x]) {
      visited[x] = true;
      loop.push_back(x);
    }
    triangulate_loop(loop, &tris);
  }
  return tris;
}

struct Table {
  std::array<std::vector<uint8_t>, 256> tris;
  Table() {
    for (int c = 0; c < 256; ++c) tris[size_t(c)] = build_config(c);
  }
};

const Table& table() {
  static const Table t;
  return t;
}

double now_seconds() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

}  // namespace

const std::vector<uint8_t>& marching_cubes_triangles(int config) {
  return table().tris.at(size_t(config));
}

GridSpec grid_for_box(const double min[3], const double max[3], int resolution) {
  if (resolution < 2) throw_error("", "resolution", "expected at least 2 samples per axis");
  double longest = 0;
  for (int a = 0; a < 3; ++a) {
    if (!(max[a] > min[a])) throw_error("", "box", "expected min < max on every axis");
    longest = std::max(longest, max[a] - min[a]);
  }
  const double h = longest / (resolution - 1);
  GridSpec g;
  for (int a = 0; a < 3; ++a) {
    const double side = max[a] - min[a];
    g.n[a] = std::max(2, int(std::lround(side / h)) + 1);
    g.origin[a] = min[a];
    g.spacing[a] = side / (g.n[a] - 1);
  }
  return g;
}

// ---- extraction ----

namespace {

class Extractor {
 public:
  Extractor(const ScalarFn& field, const GridSpec& g, const MarchingCubesOptions& o, MarchingCubesStats* stats)
      : m_field(field), m_g(g), m_o(o), m_stats(stats) {
    m_lo = o.close_boundary ? -1 : 0;
    for (int a = 0; a < 3; ++a) m_E[a] = g.n[a] + (o.close_boundary ? 2 : 0);
    m_sx = m_E[0] + 2;
    const size_t slice = size_t(m_sx) * size_t(m_E[1] + 2);
    for (auto& s : m_slices) s.assign(slice, o.outside_value);
    for (auto& f : m_inside) f.assign(size_t(m_E[0]) * size_t(m_E[1]), 0);
    const size_t plane = size_t(m_E[0]) * size_t(m_E[1]);
    for (int i = 0; i < 2; ++i) {
      m_vx[i].assign(plane, kNone);
      m_vy[i].assign(plane, kNone);
    }
    m_vz.assign(plane, kNone);
    m_mask.assign(size_t(g.n[0]) * size_t(g.n[1]), 1);
  }

  Mesh run() {
    const double t0 = now_seconds();
    const int Ez = m_E[2];
    load(0);
    load(-1);
    load(1);
    make_vertices(0, /*xy=*/true, /*z=*/false);
    for (int ez = 0; ez + 1 < Ez; ++ez) {
      load(ez + 2);
      make_vertices(ez, /*xy=*/false, /*z=*/true);
      make_vertices(ez + 1, /*xy=*/true, /*z=*/false);
      make_triangles(ez);
      std::swap(m_vx[0], m_vx[1]);
      std::swap(m_vy[0], m_vy[1]);
    }
    if (m_o.normals) fix_normals();
    if (m_stats) {
      m_stats->cells = int64_t(m_E[0] - 1) * (m_E[1] - 1) * (m_E[2] - 1);
      m_stats->samples_evaluated = m_evaluated;
      m_stats->samples_refined = m_refined;
      m_stats->max_value = m_max;
      m_stats->seconds_field = m_field_seconds;
      m_stats->seconds_total = now_seconds() - t0;
    }
    return std::move(m_mesh);
  }

 private:
  std::vector<float>& slice(int ez) { return m_slices[size_t((ez + 1) & 3)]; }
  // Inside flags of slice ez's effective samples [Ey * Ex].
  std::vector<uint8_t>& inside(int ez) { return m_inside[size_t((ez + 1) & 3)]; }
  float& at(std::vector<float>& s, int ex, int ey) { return s[size_t(ey + 1) * size_t(m_sx) + size_t(ex + 1)]; }

  // Fills the ring slot of effective slice ez in [-1, Ez]; slices are loaded in increasing order
  // (after 0 comes -1).
  void load(int ez) {
    fill_slice(ez);
    std::vector<float>& s = slice(ez);
    std::vector<uint8_t>& flags = inside(ez);
    for (int ey = 0; ey < m_E[1]; ++ey)
      for (int ex = 0; ex < m_E[0]; ++ex) flags[size_t(ey) * size_t(m_E[0]) + size_t(ex)] = in(at(s, ex, ey));
  }

  void fill_slice(int ez) {
    std::vector<float>& s = slice(ez);
    const int Ez = m_E[2];
    if (ez < 0 || ez >= Ez) {
      if (m_o.close_boundary)
        std::fill(s.begin(), s.end(), m_o.outside_value);
      else
        s = slice(std::clamp(ez, 0, Ez - 1));  // replicate: one-sided differences at the ends
      return;
    }
    const int k = ez + m_lo;
    std::fill(s.begin(), s.end(), m_o.outside_value);
    if (k >= 0 && k < m_g.n[2]) {
      const int nx = m_g.n[0], ny = m_g.n[1];
      if (m_o.slice_mask) m_o.slice_mask(k, m_mask.data());
      m_pos.clear();
      m_idx.clear();
      const float z = float(m_g.origin[2] + k * m_g.spacing[2]);
      for (int j = 0; j < ny; ++j)
        for (int i = 0; i < nx; ++i) {
          if (!m_mask[size_t(j) * size_t(nx) + size_t(i)]) continue;
          m_pos.push_back(float(m_g.origin[0] + i * m_g.spacing[0]));
          m_pos.push_back(float(m_g.origin[1] + j * m_g.spacing[1]));
          m_pos.push_back(z);
          // Offset of the sample in the padded slice storage (see at()).
          m_idx.push_back(uint32_t(j - m_lo + 1) * uint32_t(m_sx) + uint32_t(i - m_lo + 1));
        }
      m_val.resize(m_idx.size());
      const double t = now_seconds();
      if (!m_idx.empty()) m_field(m_pos.data(), int64_t(m_idx.size()), m_val.data());
      m_field_seconds += now_seconds() - t;
      m_evaluated += int64_t(m_idx.size());
      for (size_t q = 0; q < m_idx.size(); ++q) {
        const float v = m_val[q];
        if (v > m_max) m_max = v;
        // NaN counts as outside.
        s[m_idx[q]] = std::isnan(v) ? m_o.outside_value : v;
      }
    }
    if (!m_o.close_boundary) {
      // Replicate the border ring for one-sided differences.
      const int Ex = m_E[0], Ey = m_E[1];
      for (int ey = -1; ey <= Ey; ++ey) {
        const int cy = std::clamp(ey, 0, Ey - 1);
        at(s, -1, ey) = at(s, 0, cy);
        at(s, Ex, ey) = at(s, Ex - 1, cy);
      }
      for (int ex = 0; ex < Ex; ++ex) {
        at(s, ex, -1) = at(s, ex, 0);
        at(s, ex, Ey) = at(s, ex, Ey - 1);
      }
    }
  }

  bool in(float v) const { return v > m_o.iso; }

  // Gradient of effective sample (ex, ey, ez), world units.
  void gradient(int ex, int ey, int ez, float g[3]) {
    std::vector<float>& s = slice(ez);
    g[0] = float((at(s, ex + 1, ey) - at(s, ex - 1, ey)) / (2 * m_g.spacing[0]));
    g[1] = float((at(s, ex, ey + 1) - at(s, ex, ey - 1)) / (2 * m_g.spacing[1]));
    g[2] = float((at(slice(ez + 1), ex, ey) - at(slice(ez - 1), ex, ey)) / (2 * m_g.spacing[2]));
  }

  // One vertex on the edge from effective sample a to a + unit(axis), placed where the samples'
  // linear interpolation crosses iso.
  void emit_vertex(int ex, int ey, int ez, int axis, uint32_t index) {
    int b[3] = {ex, ey, ez};
    b[axis] += 1;
    const float va = at(slice(ez), ex, ey), vb = at(slice(b[2]), b[0], b[1]);
    place_vertex(ex, ey, ez, axis, crossing(va, vb), index);
    if (m_o.refine_steps > 0) m_refs[index - m_refs_base] = EdgeRef{ex, ey, ez, axis};
  }

  float crossing(float va, float vb) const {
    const float t = (m_o.iso - va) / (vb - va);
    return std::clamp(std::isfinite(t) ? t : 0.5f, 0.0f, 1.0f);
  }

  // World position at fraction t of the edge from effective sample (ex, ey, ez) along axis.
  void edge_point(int ex, int ey, int ez, int axis, double t, float* p) const {
    const int ia[3] = {ex, ey, ez};
    for (int c = 0; c < 3; ++c) {
      const double xa = m_g.origin[c] + (ia[c] + m_lo) * m_g.spacing[c];
      p[c] = float(xa + (c == axis ? t * m_g.spacing[c] : 0.0));
    }
  }

  // Bisection of the vertices [base, end) on the field itself (refine_steps halvings of the
  // bracket around the crossing, then linear interpolation inside it), for edges between two
  // real samples (the boundary layer's outside_value is not the field's).
  void refine_vertices(uint32_t base, uint32_t end) {
    const size_t n = size_t(end - base);
    std::vector<uint32_t> which;
    std::vector<float> lo, hi, vlo, vhi;
    for (size_t i = 0; i < n; ++i) {
      const EdgeRef& r = m_refs[i];
      int a[3] = {r.ex, r.ey, r.ez}, b[3] = {r.ex, r.ey, r.ez};
      b[r.axis] += 1;
      bool real = true;
      for (int c = 0; c < 3; ++c) real = real && a[c] + m_lo >= 0 && b[c] + m_lo < m_g.n[c];
      if (!real) continue;
      which.push_back(uint32_t(i));
      lo.push_back(0.0f);
      hi.push_back(1.0f);
      vlo.push_back(at(slice(a[2]), a[0], a[1]));
      vhi.push_back(at(slice(b[2]), b[0], b[1]));
    }
    const size_t m = which.size();
    if (m == 0) return;
    std::vector<float> pos(m * 3), val(m);
    for (int step = 0; step < m_o.refine_steps; ++step) {
      for (size_t q = 0; q < m; ++q) {
        const EdgeRef& r = m_refs[which[q]];
        edge_point(r.ex, r.ey, r.ez, r.axis, 0.5 * (double(lo[q]) + hi[q]), &pos[q * 3]);
      }
      const double t = now_seconds();
      m_field(pos.data(), int64_t(m), val.data());
      m_field_seconds += now_seconds() - t;
      m_refined += int64_t(m);
      for (size_t q = 0; q < m; ++q) {
        const float mid = 0.5f * (lo[q] + hi[q]);
        const float v = std::isnan(val[q]) ? m_o.outside_value : val[q];
        if (in(v) == in(vlo[q])) {
          lo[q] = mid;
          vlo[q] = v;
        } else {
          hi[q] = mid;
          vhi[q] = v;
        }
      }
    }
    for (size_t q = 0; q < m; ++q) {
      const EdgeRef& r = m_refs[which[q]];
      const float t = lo[q] + crossing(vlo[q], vhi[q]) * (hi[q] - lo[q]);
      place_vertex(r.ex, r.ey, r.ez, r.axis, t, base + which[q]);
    }
  }

  void place_vertex(int ex, int ey, int ez, int axis, float t, uint32_t index) {
    int b[3] = {ex, ey, ez};
    b[axis] += 1;
    edge_point(ex, ey, ez, axis, t, &m_mesh.positions[size_t(index) * 3]);
    if (!m_o.normals) return;
    float ga[3], gb[3];
    gradient(ex, ey, ez, ga);
    gradient(b[0], b[1], b[2], gb);
    float n[3], len2 = 0;
    for (int c = 0; c < 3; ++c) {
      n[c] = -(ga[c] + t * (gb[c] - ga[c]));
      len2 += n[c] * n[c];
    }
    const float inv = (len2 > 1e-30f && std::isfinite(len2)) ? 1.0f / std::sqrt(len2) : 0.0f;
    for (int c = 0; c < 3; ++c) m_mesh.normals[size_t(index) * 3 + c] = n[c] * inv;
  }

  // Creates the vertices of slice ez's x/y edges (xy) and/or the z edges from slice ez to ez + 1,
  // row by row in parallel; indices follow row order, so the mesh is the same for any thread count.
  void make_vertices(int ez, bool xy, bool z) {
    const int Ex = m_E[0], Ey = m_E[1];
    std::vector<uint32_t>& vx = m_vx[xy ? (ez == 0 ? 0 : 1) : 0];
    std::vector<uint32_t>& vy = m_vy[xy ? (ez == 0 ? 0 : 1) : 0];
    const uint8_t* f0 = inside(ez).data();
    const uint8_t* f1 = z ? inside(ez + 1).data() : nullptr;
    std::vector<uint32_t> row_count(size_t(Ey) + 1, 0);
    ThreadPool& pool = ThreadPool::global();
    // Slots of uncut edges keep stale values: the table only ever reads cut edges.
    auto row = [&](int ey, bool write, uint32_t next) {
      uint32_t count = 0;
      const size_t r = size_t(ey) * size_t(Ex);
      for (int ex = 0; ex < Ex; ++ex) {
        const uint8_t i0 = f0[r + size_t(ex)];
        if (xy) {
          if (ex + 1 < Ex && i0 != f0[r + size_t(ex) + 1]) {
            if (write) emit_vertex(ex, ey, ez, 0, vx[r + size_t(ex)] = next++);
            ++count;
          }
          if (ey + 1 < Ey && i0 != f0[r + size_t(Ex) + size_t(ex)]) {
            if (write) emit_vertex(ex, ey, ez, 1, vy[r + size_t(ex)] = next++);
            ++count;
          }
        }
        if (z && i0 != f1[r + size_t(ex)]) {
          if (write) emit_vertex(ex, ey, ez, 2, m_vz[r + size_t(ex)] = next++);
          ++count;
        }
      }
      return count;
    };
    pool.parallel_for(
        Ey,
        [&](int64_t b, int64_t e, int) {
          for (int64_t ey = b; ey < e; ++ey) row_count[size_t(ey) + 1] = row(int(ey), false, 0);
        },
        8);
    const uint64_t base = uint64_t(m_mesh.vertex_count());
    for (int ey = 0; ey < Ey; ++ey) row_count[size_t(ey) + 1] += row_count[size_t(ey)];
    const uint64_t total = base + row_count[size_t(Ey)];
    if (total >= uint64_t(kNone)) throw_error("", "marching cubes", "more than 2^32 - 1 vertices");
    m_mesh.positions.resize(size_t(total) * 3);
    if (m_o.normals) m_mesh.normals.resize(size_t(total) * 3);
    if (m_o.refine_steps > 0) {
      m_refs.resize(size_t(total - base));
      m_refs_base = uint32_t(base);
    }
    pool.parallel_for(
        Ey,
        [&](int64_t b, int64_t e, int) {
          for (int64_t ey = b; ey < e; ++ey) row(int(ey), true, uint32_t(base + row_count[size_t(ey)]));
        },
        8);
    if (m_o.refine_steps > 0) refine_vertices(uint32_t(base), uint32_t(total));
  }

  // Triangles of the cubes between slices ez and ez + 1.
  void make_triangles(int ez) {
    const int Ex = m_E[0], Ey = m_E[1];
    const Table& tab = table();
    const uint8_t* f0 = inside(ez).data();
    const uint8_t* f1 = inside(ez + 1).data();
    ThreadPool& pool = ThreadPool::global();
    std::vector<std::vector<uint32_t>> local(size_t(pool.size()));
    pool.parallel_for(
        Ey - 1,
        [&](int64_t b, int64_t e, int tid) {
          std::vector<uint32_t>& out = local[size_t(tid)];
          for (int64_t ey64 = b; ey64 < e; ++ey64) {
            const int ey = int(ey64);
            // Corner c = (dx, dy, dz) reads row dy of slice dz.
            const uint8_t* row[4] = {f0 + size_t(ey) * size_t(Ex), f0 + size_t(ey + 1) * size_t(Ex),
                                     f1 + size_t(ey) * size_t(Ex), f1 + size_t(ey + 1) * size_t(Ex)};
            for (int ex = 0; ex + 1 < Ex; ++ex) {
              int config = 0;
              for (int c = 0; c < 8; ++c) config |= row[c >> 1][ex + (c & 1)] << c;
              if (config == 0 || config == 255) continue;
              for (uint8_t edge : tab.tris[size_t(config)]) {
                const EdgeDef& d = kEdges[edge];
                const int dx = d.a & 1, dy = (d.a >> 1) & 1, dz = (d.a >> 2) & 1;
                uint32_t v;
                if (d.axis == 0)
                  v = m_vx[dz][size_t(ey + dy) * size_t(Ex) + size_t(ex)];
                else if (d.axis == 1)
                  v = m_vy[dz][size_t(ey) * size_t(Ex) + size_t(ex + dx)];
                else
                  v = m_vz[size_t(ey + dy) * size_t(Ex) + size_t(ex + dx)];
                out.push_back(v);
              }
            }
          }
        },
        4);
    for (const auto& l : local) m_mesh.indices.insert(m_mesh.indices.end(), l.begin(), l.end());
  }

  // Vertices whose gradient vanished get the area-weighted normal of their triangles.
  void fix_normals() {
    const int64_t nv = m_mesh.vertex_count();
    std::vector<uint8_t> bad(size_t(nv), 0);
    bool any = false;
    for (int64_t i = 0; i < nv; ++i) {
      const float* n = &m_mesh.normals[size_t(i) * 3];
      if (n[0] == 0 && n[1] == 0 && n[2] == 0) {
        bad[size_t(i)] = 1;
        any = true;
      }
    }
    if (!any) return;
    std::vector<double> acc(size_t(nv) * 3, 0.0);
    const std::vector<float>& P = m_mesh.positions;
    for (size_t f = 0; f + 2 < m_mesh.indices.size(); f += 3) {
      const uint32_t* v = &m_mesh.indices[f];
      if (!bad[v[0]] && !bad[v[1]] && !bad[v[2]]) continue;
      double u[3], w[3];
      for (int c = 0; c < 3; ++c) {
        u[c] = P[size_t(v[1]) * 3 + c] - P[size_t(v[0]) * 3 + c];
        w[c] = P[size_t(v[2]) * 3 + c] - P[size_t(v[0]) * 3 + c];
      }
      const double n[3] = {u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2], u[0] * w[1] - u[1] * w[0]};
      for (int k = 0; k < 3; ++k)
        if (bad[v[k]])
          for (int c = 0; c < 3; ++c) acc[size_t(v[k]) * 3 + c] += n[c];
    }
    for (int64_t i = 0; i < nv; ++i) {
      if (!bad[size_t(i)]) continue;
      const double* a = &acc[size_t(i) * 3];
      const double len = std::sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
      for (int c = 0; c < 3; ++c)
        m_mesh.normals[size_t(i) * 3 + c] = len > 0 ? float(a[c] / len) : (c == 2 ? 1.0f : 0.0f);
    }
  }

  const ScalarFn& m_field;
  GridSpec m_g;
  MarchingCubesOptions m_o;
  MarchingCubesStats* m_stats;
  int m_lo = 0;
  int m_E[3] = {0, 0, 0};
  int m_sx = 0;
  std::array<std::vector<float>, 4> m_slices;    // ring of padded slices ez - 1 .. ez + 2
  std::array<std::vector<uint8_t>, 4> m_inside;  // their inside flags, unpadded
  std::vector<uint32_t> m_vx[2], m_vy[2], m_vz;  // vertex of each edge: [0] bottom slice, [1] top
  std::vector<uint8_t> m_mask;
  std::vector<float> m_pos, m_val;
  std::vector<uint32_t> m_idx;
  struct EdgeRef {
    int ex, ey, ez, axis;
  };
  std::vector<EdgeRef> m_refs;  // the edge of each vertex make_vertices created last (refine_steps > 0)
  uint32_t m_refs_base = 0;
  Mesh m_mesh;
  int64_t m_evaluated = 0, m_refined = 0;
  double m_field_seconds = 0;
  float m_max = -INFINITY;
};

}  // namespace

Mesh marching_cubes(const ScalarFn& field, const GridSpec& grid, const MarchingCubesOptions& options,
                    MarchingCubesStats* stats) {
  for (int a = 0; a < 3; ++a) {
    if (grid.n[a] < 2) throw_error("", "marching cubes grid", "expected at least 2 samples per axis");
    if (!(grid.spacing[a] > 0) || !std::isfinite(grid.spacing[a]) || !std::isfinite(grid.origin[a]))
      throw_error("", "marching cubes grid", "expected a finite origin and positive spacing");
  }
  if (options.close_boundary && !(options.outside_value <= options.iso))
    throw_error("", "marching cubes", "outside_value must not be inside (expected outside_value <= iso)");
  if (int64_t(grid.n[0] + 2) * (grid.n[1] + 2) > (int64_t(1) << 31))
    throw_error("", "marching cubes grid", "slice too large");
  Extractor x(field, grid, options, stats);
  return x.run();
}

}  // namespace pleno
