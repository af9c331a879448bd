#include "core/nerf/snapshot.h"

#include <cmath>
#include <cstring>
#include <memory>

#include "core/util/crc32.h"
#include "core/util/error.h"
#include "core/nerf/field.h"
#include "core/util/file_util.h"
#include "core/util/log.h"

namespace pleno {
namespace {

constexpr char kMagic[8] = {'P', 'L', 'E', 'N', 'O', 'S', 'N', 'P'};

template <class T>
void put(std::vector<uint8_t>& out, T v) {
  const auto* p = reinterpret_cast<const uint8_t*>(&v);
  out.insert(out.end(), p, p + sizeof(T));
}

void put_floats(std::vector<uint8_t>& out, const std::vector<float>& v) {
  const auto* p = reinterpret_cast<const uint8_t*>(v.data());
  out.insert(out.end(), p, p + v.size() * sizeof(float));
}

class Reader {
 public:
  Reader(const uint8_t* d, size_t n, const std::string& name) : m_d(d), m_n(n), m_name(name) {}
  template <class T>
  T get(const char* field) {
    need(sizeof(T), field);
    T v;
    std::memcpy(&v, m_d + m_pos, sizeof(T));
    m_pos += sizeof(T);
    return v;
  }
  std::vector<float> floats(uint64_t count, const char* field) {
    if (count > (m_n - m_pos) / sizeof(float)) fail(field, "truncated: the file ends inside this section");
    std::vector<float> v(static_cast<size_t>(count));
    // An empty section has no destination (memcpy to null is undefined even for 0 bytes).
    if (count > 0) std::memcpy(v.data(), m_d + m_pos, size_t(count) * sizeof(float));
    m_pos += size_t(count) * sizeof(float);
    return v;
  }
  std::string bytes(uint64_t count, const char* field) {
    if (count > m_n - m_pos) fail(field, "truncated: the file ends inside this section");
    std::string s(reinterpret_cast<const char*>(m_d + m_pos), size_t(count));
    m_pos += size_t(count);
    return s;
  }
  size_t pos() const { return m_pos; }
  [[noreturn]] void fail(const char* field, const std::string& what) const { throw_error(m_name, field, what); }

 private:
  void need(size_t k, const char* field) const {
    if (m_n - m_pos < k) fail(field, "truncated: the file ends inside this section");
  }
  const uint8_t* m_d;
  size_t m_n, m_pos = 0;
  std::string m_name;
};

}  // namespace

std::vector<uint8_t> serialize_snapshot(const Snapshot& s) {
  std::vector<uint8_t> out(kMagic, kMagic + 8);
  put<uint32_t>(out, kSnapshotVersion);
  const std::string json = s.config.dump();
  put<uint64_t>(out, json.size());
  out.insert(out.end(), json.begin(), json.end());
  put<uint64_t>(out, s.params.size());
  put_floats(out, s.params);
  put<uint64_t>(out, s.optimizer_state.size());
  put_floats(out, s.optimizer_state);
  put<uint32_t>(out, uint32_t(s.occupancy_resolution));
  put<uint32_t>(out, uint32_t(s.occupancy_cascades));
  put<uint32_t>(out, uint32_t(s.occupancy_updates));
  put_floats(out, s.occupancy);
  put<uint32_t>(out, crc32(out.data(), out.size()));
  return out;
}

Snapshot parse_snapshot(const uint8_t* data, size_t size, const std::string& name) {
  Reader r(data, size, name);
  if (size < 8 || std::memcmp(data, kMagic, 8) != 0) r.fail("magic", "not a Pleno snapshot (expected \"PLENOSNP\")");
  r.bytes(8, "magic");
  const uint32_t version = r.get<uint32_t>("format_version");
  if (version > kSnapshotVersion)
    r.fail("format_version", "written by a newer Pleno (format " + std::to_string(version) + "); this build reads up to " +
                                 std::to_string(kSnapshotVersion));
  if (version == 0) r.fail("format_version", "expected 1 or later, got 0");
  // The CRC covers everything; check it before trusting any size field beyond the header.
  if (size < 16) r.fail("crc", "truncated: too short to hold a snapshot");
  uint32_t stored_crc;
  std::memcpy(&stored_crc, data + size - 4, 4);
  Snapshot s;
  const uint64_t json_size = r.get<uint64_t>("config");
  s.config = nlohmann::json::parse(r.bytes(json_size, "config"), nullptr, false);
  if (s.config.is_discarded() || !s.config.is_object()) r.fail("config", "not a valid JSON object");
  s.params = r.floats(r.get<uint64_t>("params"), "params");
  s.optimizer_state = r.floats(r.get<uint64_t>("optimizer_state"), "optimizer_state");
  s.occupancy_resolution = int(r.get<uint32_t>("occupancy"));
  s.occupancy_cascades = version >= 2 ? int(r.get<uint32_t>("occupancy")) : 1;
  s.occupancy_updates = int(r.get<uint32_t>("occupancy"));
  if (s.occupancy_resolution > 1024) r.fail("occupancy", "resolution above 1024");
  if (s.occupancy_cascades < 1 || s.occupancy_cascades > 8)
    r.fail("occupancy", "expected 1 to 8 cascades, got " + std::to_string(s.occupancy_cascades));
  const uint64_t res = uint64_t(s.occupancy_resolution);
  s.occupancy = r.floats(uint64_t(s.occupancy_cascades) * res * res * res, "occupancy");
  if (r.pos() + 4 != size)
    r.fail("crc", r.pos() + 4 > size ? "truncated: the file ends before its checksum"
                                     : "unexpected " + std::to_string(size - r.pos() - 4) + " trailing bytes");
  if (crc32(data, size - 4) != stored_crc) r.fail("crc", "checksum mismatch: the file is corrupt");
  return s;
}

void check_snapshot_model(const Snapshot& s, const std::string& name) {
  const nlohmann::json& c = s.config;
  auto field = c.find("field");
  if (field == c.end() || !field->is_object())
    throw_error(name, "config.field", "missing; expected the field configuration object");
  std::unique_ptr<Field> f;
  try {
    f = make_field(*field);
  } catch (const std::exception& e) {
    throw_error(name, "config.field", e.what());
  }
  // Hierarchical fields (nerf) keep a coarse copy of the network after the fine one.
  const size_t needed = f->n_params() * (f->sampling().hierarchical() ? 2 : 1);
  if (needed != s.params.size())
    throw_error(name, "params",
                strprintf("holds %zu parameters but its field configuration needs %zu; expected a snapshot whose "
                          "parameters match its field",
                          s.params.size(), needed));
  auto aabb = c.find("aabb");
  bool ok = aabb != c.end() && aabb->is_array() && aabb->size() == 6;
  for (size_t i = 0; ok && i < 6; ++i) ok = (*aabb)[i].is_number() && std::isfinite((*aabb)[i].get<double>());
  for (size_t i = 0; ok && i < 3; ++i) ok = (*aabb)[i + 3].get<double>() > (*aabb)[i].get<double>();
  if (!ok) throw_error(name, "config.aabb", "expected 6 finite numbers [min x, min y, min z, max x, max y, max z], max > min");
}

void save_snapshot(const std::string& path, const Snapshot& s) {
  std::vector<uint8_t> bytes = serialize_snapshot(s);
  write_file_atomic(path, bytes.data(), bytes.size());
  // Temporaries of earlier saves that were killed mid-write.
  remove_stale_temp_files(path);
}

Snapshot load_snapshot(const std::string& path) {
  std::vector<uint8_t> bytes = read_file_bytes(path, uint64_t(1) << 34);
  Snapshot s = parse_snapshot(bytes.data(), bytes.size(), path);
  check_snapshot_model(s, path);
  return s;
}

}  // namespace pleno
