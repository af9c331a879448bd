#pragma once
// Snapshot files (.pleno): everything needed to render a trained field and to resume training.
//
// Layout (little-endian):
//   "PLENOSNP"                8-byte magic
//   u32 format_version        kSnapshotVersion; newer files are refused
//   u64 json_size, json       the configuration (field, trainer, scene box, step, ...)
//   u64 n_params, f32[n]      field parameters
//   u64 n_opt, f32[n_opt]     optimiser state (may be 0)
//   u32 occ_res, u32 occ_cascades (format 2 on; 1 before), u32 occ_updates,
//   f32[occ_cascades * occ_res^3]   occupancy grid values (occ_res may be 0)
//   u32 crc32                 of every byte before it
// Written to a temporary file, fsynced and renamed, so the previous snapshot survives any
// failure or crash during a save.
#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace pleno {

// 2: occupancy cascades. Format 1 files (one cascade) still load.
constexpr uint32_t kSnapshotVersion = 2;

struct Snapshot {
  nlohmann::json config;
  std::vector<float> params;
  std::vector<float> optimizer_state;
  int occupancy_resolution = 0;
  int occupancy_cascades = 1;
  int occupancy_updates = 0;
  std::vector<float> occupancy;  // [cascades * res^3]
};

std::vector<uint8_t> serialize_snapshot(const Snapshot& s);
// Throws pleno::Error naming `name` (usually the path) and what is wrong: truncated, bad magic,
// newer version, bad CRC, inconsistent sizes.
Snapshot parse_snapshot(const uint8_t* data, size_t size, const std::string& name);

// The parts of the config a model is built from, against the rest of the file: "field" builds
// (make_field), its parameter count is params.size(), "aabb" is 6 finite numbers with max > min.
// Errors name `name` and the entry.
void check_snapshot_model(const Snapshot& s, const std::string& name);

// Atomic (see above); also removes temporaries that earlier saves to `path` left when killed.
void save_snapshot(const std::string& path, const Snapshot& s);
// parse_snapshot + check_snapshot_model, errors naming the path.
Snapshot load_snapshot(const std::string& path);

}  // namespace pleno
