#include "core/mesh/mesh.h"

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <sstream>
#include <unordered_map>

#include "core/util/error.h"
#include "core/util/file_util.h"

namespace pleno {

float srgb_to_linear(float c) {
  c = std::clamp(c, 0.0f, 1.0f);
  return c <= 0.04045f ? c / 12.92f : std::pow((c + 0.055f) / 1.055f, 2.4f);
}

float linear_to_srgb(float c) {
  c = std::clamp(c, 0.0f, 1.0f);
  return c <= 0.0031308f ? 12.92f * c : 1.055f * std::pow(c, 1.0f / 2.4f) - 0.055f;
}

void validate_mesh(const Mesh& m, const std::string& name) {
  if (m.positions.size() % 3 != 0) throw_error(name, "positions", "size is not a multiple of 3");
  const size_t n = m.positions.size();
  if (!m.normals.empty() && m.normals.size() != n)
    throw_error(name, "normals",
                "holds " + std::to_string(m.normals.size()) + " floats; expected " + std::to_string(n));
  if (!m.colours.empty() && m.colours.size() != n)
    throw_error(name, "colours",
                "holds " + std::to_string(m.colours.size()) + " floats; expected " + std::to_string(n));
  if (m.indices.size() % 3 != 0) throw_error(name, "indices", "size is not a multiple of 3");
  const uint64_t nv = uint64_t(m.vertex_count());
  if (nv > uint64_t(INT32_MAX)) throw_error(name, "positions", "more than 2^31 - 1 vertices");
  for (uint32_t i : m.indices)
    if (i >= nv)
      throw_error(name, "indices",
                  "index " + std::to_string(i) + " out of range (vertices: " + std::to_string(nv) + ")");
}

// ---- topology and geometry ----

MeshTopology mesh_topology(const Mesh& m) {
  MeshTopology t;
  t.triangles = m.triangle_count();
  // Directed edge counts keyed by (min, max) with the count of each direction.
  struct Uses {
    int32_t forward = 0, backward = 0;  // forward: min -> max
  };
  std::unordered_map<uint64_t, Uses> edges;
  edges.reserve(size_t(t.triangles) * 3 / 2 + 1);
  std::vector<uint8_t> used(size_t(m.vertex_count()), 0);
  for (int64_t f = 0; f < t.triangles; ++f) {
    const uint32_t* v = &m.indices[size_t(f) * 3];
    if (v[0] == v[1] || v[1] == v[2] || v[0] == v[2]) ++t.degenerate_triangles;
    for (int k = 0; k < 3; ++k) {
      used[v[k]] = 1;
      const uint32_t a = v[k], b = v[(k + 1) % 3];
      const uint64_t key = (uint64_t(std::min(a, b)) << 32) | std::max(a, b);
      Uses& u = edges[key];
      if (a < b)
        ++u.forward;
      else
        ++u.backward;
    }
  }
  t.edges = int64_t(edges.size());
  for (const auto& [key, u] : edges) {
    const int total = u.forward + u.backward;
    if (total == 1) ++t.boundary_edges;
    if (total > 2) ++t.non_manifold_edges;
    if (total == 2 && u.forward != 1) ++t.misoriented_edges;
  }
  for (uint8_t u : used) t.vertices += u;
  t.euler_characteristic = t.vertices - t.edges + t.triangles;
  return t;
}

namespace {
void triangle_corners(const Mesh& m, int64_t f, double p[3][3]) {
  for (int k = 0; k < 3; ++k)
    for (int a = 0; a < 3; ++a) p[k][a] = m.positions[size_t(m.indices[size_t(f) * 3 + k]) * 3 + a];
}
}  // namespace

double mesh_area(const Mesh& m) {
  double sum = 0;
  for (int64_t f = 0; f < m.triangle_count(); ++f) {
    double p[3][3];
    triangle_corners(m, f, p);
    const double u[3] = {p[1][0] - p[0][0], p[1][1] - p[0][1], p[1][2] - p[0][2]};
    const double v[3] = {p[2][0] - p[0][0], p[2][1] - p[0][1], p[2][2] - p[0][2]};
    const double c[3] = {u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]};
    sum += 0.5 * std::sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]);
  }
  return sum;
}

double mesh_signed_volume(const Mesh& m) {
  double sum = 0;
  for (int64_t f = 0; f < m.triangle_count(); ++f) {
    double p[3][3];
    triangle_corners(m, f, p);
    // p0 . (p1 x p2) / 6: the tetrahedron with the origin.
    sum += (p[0][0] * (p[1][1] * p[2][2] - p[1][2] * p[2][1]) - p[0][1] * (p[1][0] * p[2][2] - p[1][2] * p[2][0]) +
            p[0][2] * (p[1][0] * p[2][1] - p[1][1] * p[2][0])) /
           6.0;
  }
  return sum;
}

// ---- components ----

namespace {
uint32_t find_root(std::vector<uint32_t>& parent, uint32_t x) {
  while (parent[x] != x) x = parent[x] = parent[parent[x]];
  return x;
}
}  // namespace

MeshComponents mesh_components(const Mesh& m) {
  const int64_t nv = m.vertex_count(), nt = m.triangle_count();
  std::vector<uint32_t> parent(static_cast<size_t>(nv));
  for (int64_t i = 0; i < nv; ++i) parent[size_t(i)] = uint32_t(i);
  for (int64_t f = 0; f < nt; ++f) {
    const uint32_t a = find_root(parent, m.indices[size_t(f) * 3]);
    for (int k = 1; k < 3; ++k) {
      const uint32_t b = find_root(parent, m.indices[size_t(f) * 3 + k]);
      if (b != a) parent[b] = a;
    }
  }
  // Root -> provisional id in order of first appearance, then renumber by size.
  std::vector<int32_t> id_of_root(static_cast<size_t>(nv), -1);
  MeshComponents c;
  c.of_triangle.resize(size_t(nt));
  std::vector<int64_t> sizes;
  for (int64_t f = 0; f < nt; ++f) {
    const uint32_t r = find_root(parent, m.indices[size_t(f) * 3]);
    if (id_of_root[r] < 0) {
      id_of_root[r] = int32_t(sizes.size());
      sizes.push_back(0);
    }
    c.of_triangle[size_t(f)] = id_of_root[r];
    ++sizes[size_t(id_of_root[r])];
  }
  std::vector<int32_t> order(sizes.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = int32_t(i);
  std::stable_sort(order.begin(), order.end(),
                   [&](int32_t a, int32_t b) { return sizes[size_t(a)] > sizes[size_t(b)]; });
  std::vector<int32_t> rank(sizes.size());
  c.triangles.resize(sizes.size());
  for (size_t i = 0; i < order.size(); ++i) {
    rank[size_t(order[i])] = int32_t(i);
    c.triangles[i] = sizes[size_t(order[i])];
  }
  for (int32_t& id : c.of_triangle) id = rank[size_t(id)];
  return c;
}

int64_t remove_small_components(Mesh* m, int64_t min_triangles) {
  const MeshComponents c = mesh_components(*m);
  int64_t removed = 0;
  for (int64_t t : c.triangles) removed += t < min_triangles;
  if (removed == 0) return 0;
  std::vector<uint32_t> indices;
  indices.reserve(m->indices.size());
  for (int64_t f = 0; f < m->triangle_count(); ++f)
    if (c.triangles[size_t(c.of_triangle[size_t(f)])] >= min_triangles)
      indices.insert(indices.end(), &m->indices[size_t(f) * 3], &m->indices[size_t(f) * 3] + 3);
  // Keep the vertices still referenced, in their order.
  std::vector<uint32_t> remap(static_cast<size_t>(m->vertex_count()), UINT32_MAX);
  for (uint32_t v : indices) remap[v] = 0;
  uint32_t next = 0;
  for (size_t v = 0; v < remap.size(); ++v)
    if (remap[v] == 0) {
      remap[v] = next;
      for (auto* arr : {&m->positions, &m->normals, &m->colours})
        if (!arr->empty())
          for (int a = 0; a < 3; ++a) (*arr)[size_t(next) * 3 + size_t(a)] = (*arr)[v * 3 + size_t(a)];
      ++next;
    }
  for (auto* arr : {&m->positions, &m->normals, &m->colours})
    if (!arr->empty()) arr->resize(size_t(next) * 3);
  for (uint32_t& v : indices) v = remap[v];
  m->indices = std::move(indices);
  return removed;
}

// ---- PLY writing ----

namespace {

struct File {
  FILE* f = nullptr;
  ~File() {
    if (f) std::fclose(f);
  }
};

class PlyWriter {
 public:
  PlyWriter(const std::string& path) : m_path(path), m_tmp(temp_path_for(path)) {
    m_file.f = std::fopen(m_tmp.c_str(), "wb");
    if (!m_file.f) throw_error(path, "", std::string("cannot open for writing: ") + std::strerror(errno));
    m_buf.reserve(kFlush * 2);
  }
  ~PlyWriter() {
    if (!m_done) {
      if (m_file.f) std::fclose(m_file.f);
      m_file.f = nullptr;
      std::remove(m_tmp.c_str());
    }
  }
  template <typename T>
  void put(T v) {
    const size_t at = m_buf.size();
    m_buf.resize(at + sizeof(T));
    std::memcpy(&m_buf[at], &v, sizeof(T));  // x86-64 is little endian, as the header says
    if (m_buf.size() >= kFlush) flush();
  }
  void text(const std::string& s) { m_buf.insert(m_buf.end(), s.begin(), s.end()); }
  void finish() {
    flush();
    const bool bad = std::fclose(m_file.f) != 0;
    m_file.f = nullptr;
    if (bad) {
      std::remove(m_tmp.c_str());
      throw_error(m_path, "", std::string("write failed: ") + std::strerror(errno));
    }
    commit_temp_file(m_tmp, m_path);
    m_done = true;
  }

 private:
  static constexpr size_t kFlush = size_t(1) << 20;
  void flush() {
    if (!m_buf.empty() && std::fwrite(m_buf.data(), 1, m_buf.size(), m_file.f) != m_buf.size())
      throw_error(m_path, "", std::string("write failed: ") + std::strerror(errno));
    m_buf.clear();
  }
  std::string m_path, m_tmp;
  File m_file;
  std::vector<char> m_buf;
  bool m_done = false;
};

}  // namespace

void write_ply(const std::string& path, const Mesh& m) {
  validate_mesh(m, path);
  ensure_parent_dir(path);
  PlyWriter w(path);
  std::ostringstream h;
  h << "ply\nformat binary_little_endian 1.0\ncomment written by pleno\n";
  h << "element vertex " << m.vertex_count() << "\nproperty float x\nproperty float y\nproperty float z\n";
  if (!m.normals.empty()) h << "property float nx\nproperty float ny\nproperty float nz\n";
  if (!m.colours.empty()) h << "property uchar red\nproperty uchar green\nproperty uchar blue\n";
  if (m.triangle_count() > 0)
    h << "element face " << m.triangle_count() << "\nproperty list uchar int vertex_indices\n";
  h << "end_header\n";
  w.text(h.str());
  for (int64_t i = 0; i < m.vertex_count(); ++i) {
    for (int a = 0; a < 3; ++a) w.put<float>(m.positions[size_t(i) * 3 + a]);
    if (!m.normals.empty())
      for (int a = 0; a < 3; ++a) w.put<float>(m.normals[size_t(i) * 3 + a]);
    if (!m.colours.empty())
      for (int a = 0; a < 3; ++a)
        w.put<uint8_t>(uint8_t(std::lround(std::clamp(m.colours[size_t(i) * 3 + a], 0.0f, 1.0f) * 255.0f)));
  }
  for (int64_t f = 0; f < m.triangle_count(); ++f) {
    w.put<uint8_t>(3);
    for (int k = 0; k < 3; ++k) w.put<int32_t>(int32_t(m.indices[size_t(f) * 3 + k]));
  }
  w.finish();
}

// ---- PLY reading ----

namespace {

enum class PlyType { kChar, kUChar, kShort, kUShort, kInt, kUInt, kFloat, kDouble };

bool parse_ply_type(const std::string& s, PlyType* t) {
  static const std::pair<const char*, PlyType> kNames[] = {
      {"char", PlyType::kChar},     {"int8", PlyType::kChar},     {"uchar", PlyType::kUChar},
      {"uint8", PlyType::kUChar},   {"short", PlyType::kShort},   {"int16", PlyType::kShort},
      {"ushort", PlyType::kUShort}, {"uint16", PlyType::kUShort}, {"int", PlyType::kInt},
      {"int32", PlyType::kInt},     {"uint", PlyType::kUInt},     {"uint32", PlyType::kUInt},
      {"float", PlyType::kFloat},   {"float32", PlyType::kFloat}, {"double", PlyType::kDouble},
      {"float64", PlyType::kDouble}};
  for (const auto& [name, type] : kNames)
    if (s == name) {
      *t = type;
      return true;
    }
  return false;
}

int ply_size(PlyType t) {
  switch (t) {
    case PlyType::kChar:
    case PlyType::kUChar:
      return 1;
    case PlyType::kShort:
    case PlyType::kUShort:
      return 2;
    case PlyType::kInt:
    case PlyType::kUInt:
    case PlyType::kFloat:
      return 4;
    case PlyType::kDouble:
      return 8;
  }
  return 0;
}

struct PlyProperty {
  std::string name;
  PlyType type = PlyType::kFloat;
  bool list = false;
  PlyType count_type = PlyType::kUChar;
};

struct PlyElement {
  std::string name;
  int64_t count = 0;
  std::vector<PlyProperty> props;
};

// Reads values from the body, binary little endian or ASCII tokens.
class PlyReader {
 public:
  PlyReader(const std::string& path, const uint8_t* data, size_t size, size_t at, bool ascii)
      : m_path(path), m_data(data), m_size(size), m_at(at), m_ascii(ascii) {}

  double value(PlyType t) {
    if (m_ascii) return token();
    const int n = ply_size(t);
    if (m_at + size_t(n) > m_size)
      throw_error(m_path, "", "truncated: the body ends before the header's element counts");
    const uint8_t* p = m_data + m_at;
    m_at += size_t(n);
    switch (t) {
      case PlyType::kChar:
        return double(int8_t(p[0]));
      case PlyType::kUChar:
        return double(p[0]);
      case PlyType::kShort: {
        int16_t v;
        std::memcpy(&v, p, 2);
        return v;
      }
      case PlyType::kUShort: {
        uint16_t v;
        std::memcpy(&v, p, 2);
        return v;
      }
      case PlyType::kInt: {
        int32_t v;
        std::memcpy(&v, p, 4);
        return v;
      }
      case PlyType::kUInt: {
        uint32_t v;
        std::memcpy(&v, p, 4);
        return v;
      }
      case PlyType::kFloat: {
        float v;
        std::memcpy(&v, p, 4);
        return v;
      }
      case PlyType::kDouble: {
        double v;
        std::memcpy(&v, p, 8);
        return v;
      }
    }
    return 0;
  }

 private:
  double token() {
    while (m_at < m_size && std::isspace(m_data[m_at])) ++m_at;
    if (m_at >= m_size) throw_error(m_path, "", "truncated: the body ends before the header's element counts");
    const char* b = reinterpret_cast<const char*>(m_data + m_at);
    size_t e = m_at;
    while (e < m_size && !std::isspace(m_data[e])) ++e;
    std::string s(b, e - m_at);
    m_at = e;
    char* end = nullptr;
    const double v = std::strtod(s.c_str(), &end);
    if (end != s.c_str() + s.size()) throw_error(m_path, "", "bad number '" + s + "' in the ASCII body");
    return v;
  }
  std::string m_path;
  const uint8_t* m_data;
  size_t m_size, m_at;
  bool m_ascii;
};

}  // namespace

Mesh read_ply(const std::string& path) {
  const std::vector<uint8_t> bytes = read_file_bytes(path);
  size_t at = 0;
  auto next_line = [&]() -> std::string {
    size_t e = at;
    while (e < bytes.size() && bytes[e] != '\n') ++e;
    if (e >= bytes.size()) throw_error(path, "header", "no end_header line");
    std::string line(reinterpret_cast<const char*>(bytes.data() + at), e - at);
    at = e + 1;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    return line;
  };
  if (next_line() != "ply") throw_error(path, "", "not a PLY file (expected 'ply' on the first line)");
  bool ascii = false, have_format = false;
  std::vector<PlyElement> elements;
  for (;;) {
    const std::string line = next_line();
    std::istringstream in(line);
    std::string word;
    in >> word;
    if (word == "end_header") break;
    if (word == "comment" || word == "obj_info" || word.empty()) continue;
    if (word == "format") {
      std::string f;
      in >> f;
      if (f == "ascii")
        ascii = true;
      else if (f != "binary_little_endian")
        throw_error(path, "format", "'" + f + "' is not supported; expected binary_little_endian or ascii");
      have_format = true;
    } else if (word == "element") {
      PlyElement e;
      if (!(in >> e.name >> e.count) || e.count < 0) throw_error(path, "header", "bad element line '" + line + "'");
      elements.push_back(e);
    } else if (word == "property") {
      if (elements.empty()) throw_error(path, "header", "property before any element");
      PlyProperty p;
      std::string type;
      in >> type;
      if (type == "list") {
        std::string ct, vt;
        in >> ct >> vt >> p.name;
        p.list = true;
        if (!parse_ply_type(ct, &p.count_type) || !parse_ply_type(vt, &p.type))
          throw_error(path, "header", "bad property line '" + line + "'");
      } else {
        in >> p.name;
        if (!parse_ply_type(type, &p.type)) throw_error(path, "header", "unknown property type in '" + line + "'");
      }
      elements.back().props.push_back(p);
    } else {
      throw_error(path, "header", "unexpected line '" + line + "'");
    }
  }
  if (!have_format) throw_error(path, "header", "no format line");

  Mesh m;
  PlyReader r(path, bytes.data(), bytes.size(), at, ascii);
  const uint64_t max_items = bytes.size();  // every item takes at least one byte (binary) or character
  for (const PlyElement& e : elements) {
    if (uint64_t(e.count) > max_items)
      throw_error(path, e.name, "count " + std::to_string(e.count) + " exceeds the file size");
    if (e.name == "vertex") {
      int ix[3] = {-1, -1, -1}, in_[3] = {-1, -1, -1}, ic[3] = {-1, -1, -1};
      const char* kPos[3] = {"x", "y", "z"};
      const char* kNrm[3] = {"nx", "ny", "nz"};
      const char* kCol[3] = {"red", "green", "blue"};
      for (int k = 0; k < int(e.props.size()); ++k)
        for (int a = 0; a < 3; ++a) {
          if (e.props[size_t(k)].list) continue;
          if (e.props[size_t(k)].name == kPos[a]) ix[a] = k;
          if (e.props[size_t(k)].name == kNrm[a]) in_[a] = k;
          if (e.props[size_t(k)].name == kCol[a]) ic[a] = k;
        }
      if (ix[0] < 0 || ix[1] < 0 || ix[2] < 0) throw_error(path, "vertex", "expected properties x, y and z");
      const bool has_n = in_[0] >= 0 && in_[1] >= 0 && in_[2] >= 0;
      const bool has_c = ic[0] >= 0 && ic[1] >= 0 && ic[2] >= 0;
      m.positions.resize(size_t(e.count) * 3);
      if (has_n) m.normals.resize(size_t(e.count) * 3);
      if (has_c) m.colours.resize(size_t(e.count) * 3);
      std::vector<double> vals(e.props.size());
      for (int64_t i = 0; i < e.count; ++i) {
        for (size_t k = 0; k < e.props.size(); ++k) {
          const PlyProperty& p = e.props[k];
          if (p.list) {
            const int64_t n = int64_t(r.value(p.count_type));
            for (int64_t j = 0; j < n; ++j) r.value(p.type);
            vals[k] = 0;
          } else {
            vals[k] = r.value(p.type);
          }
        }
        for (int a = 0; a < 3; ++a) {
          m.positions[size_t(i) * 3 + a] = float(vals[size_t(ix[a])]);
          if (has_n) m.normals[size_t(i) * 3 + a] = float(vals[size_t(in_[a])]);
          if (has_c) {
            const PlyType t = e.props[size_t(ic[a])].type;
            const double scale = (t == PlyType::kFloat || t == PlyType::kDouble) ? 1.0
                                 : t == PlyType::kUShort                         ? 1.0 / 65535
                                                                                 : 1.0 / 255;
            m.colours[size_t(i) * 3 + a] = float(vals[size_t(ic[a])] * scale);
          }
        }
      }
    } else if (e.name == "face") {
      for (int64_t i = 0; i < e.count; ++i)
        for (const PlyProperty& p : e.props) {
          if (!p.list) {
            r.value(p.type);
            continue;
          }
          const int64_t n = int64_t(r.value(p.count_type));
          if (n < 0 || n > 1 << 20) throw_error(path, "face", "bad vertex count " + std::to_string(n));
          std::vector<uint32_t> poly(static_cast<size_t>(n));
          for (int64_t j = 0; j < n; ++j) {
            const double v = r.value(p.type);
            if (!(v >= 0 && v <= double(UINT32_MAX))) throw_error(path, "face", "bad vertex index");
            poly[size_t(j)] = uint32_t(v);
          }
          if (p.name != "vertex_indices" && p.name != "vertex_index") continue;
          for (int64_t j = 1; j + 1 < n; ++j) {
            m.indices.push_back(poly[0]);
            m.indices.push_back(poly[size_t(j)]);
            m.indices.push_back(poly[size_t(j) + 1]);
          }
        }
    } else {
      for (int64_t i = 0; i < e.count; ++i)
        for (const PlyProperty& p : e.props) {
          const int64_t n = p.list ? int64_t(r.value(p.count_type)) : 1;
          for (int64_t j = 0; j < n; ++j) r.value(p.type);
        }
    }
  }
  validate_mesh(m, path);
  return m;
}

}  // namespace pleno
