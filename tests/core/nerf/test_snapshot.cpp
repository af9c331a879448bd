#include "core/nerf/snapshot.h"

#include <gtest/gtest.h>

#include <filesystem>

#include "core/util/error.h"
#include "core/nerf/field.h"
#include "core/util/file_util.h"

namespace fs = std::filesystem;

namespace pleno {
namespace {

Snapshot sample_snapshot() {
  Snapshot s;
  // A small field, so the snapshot is consistent (load_snapshot checks the parameter count).
  const nlohmann::json field = {
      {"type", "ngp"},
      {"grid", {{"type", "hash_grid"}, {"n_levels", 2}, {"log2_hashmap_size", 6}, {"base_resolution", 4}, {"finest_resolution", 8}}}};
  s.config = {{"field", field}, {"aabb", {-1, -1, -1, 1, 1, 1}}, {"step", 42}};
  const size_t n = make_field(field)->n_params();
  for (size_t i = 0; i < n; ++i) s.params.push_back(0.001f * float(i % 1000) - 0.3f);
  s.optimizer_state = {1, 2, 3};
  s.occupancy_resolution = 4;
  s.occupancy_updates = 3;
  s.occupancy.assign(64, 0.5f);
  return s;
}

void expect_error_with(const std::vector<uint8_t>& bytes, const std::string& fragment) {
  try {
    parse_snapshot(bytes.data(), bytes.size(), "x.pleno");
    FAIL() << "expected an error containing " << fragment;
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("x.pleno"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find(fragment), std::string::npos) << e.what();
  }
}

TEST(Snapshot, RoundTripIsExact) {
  Snapshot s = sample_snapshot();
  std::vector<uint8_t> b = serialize_snapshot(s);
  Snapshot r = parse_snapshot(b.data(), b.size(), "mem");
  EXPECT_EQ(r.config, s.config);
  EXPECT_EQ(r.params, s.params);
  EXPECT_EQ(r.optimizer_state, s.optimizer_state);
  EXPECT_EQ(r.occupancy, s.occupancy);
  EXPECT_EQ(r.occupancy_resolution, 4);
  EXPECT_EQ(r.occupancy_updates, 3);
}

TEST(Snapshot, EveryTruncationIsRejected) {
  std::vector<uint8_t> b = serialize_snapshot(sample_snapshot());
  for (size_t n : {size_t(0), size_t(4), size_t(8), size_t(12), size_t(20), b.size() / 2, b.size() - 1}) {
    std::vector<uint8_t> cut(b.begin(), b.begin() + n);
    EXPECT_THROW(parse_snapshot(cut.data(), cut.size(), "x.pleno"), Error) << n;
  }
}

TEST(Snapshot, CorruptionNewerVersionAndBadMagicAreNamed) {
  std::vector<uint8_t> b = serialize_snapshot(sample_snapshot());
  std::vector<uint8_t> flipped = b;
  flipped[b.size() / 2] ^= 0x40;  // inside the parameters
  expect_error_with(flipped, "checksum");
  std::vector<uint8_t> newer = b;
  newer[8] = 99;
  expect_error_with(newer, "newer");
  std::vector<uint8_t> magic = b;
  magic[0] = 'X';
  expect_error_with(magic, "magic");
  std::vector<uint8_t> trailing = b;
  trailing.insert(trailing.end() - 4, 0);
  expect_error_with(trailing, "crc");
}

TEST(Snapshot, SaveReplacesAtomicallyAndLoads) {
  fs::path dir = fs::temp_directory_path() / ("pleno_snap_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const std::string path = (dir / "s.pleno").string();
  Snapshot s = sample_snapshot();
  save_snapshot(path, s);
  s.params[0] = 123.0f;
  save_snapshot(path, s);
  EXPECT_EQ(load_snapshot(path).params[0], 123.0f);
  // No temporary files left behind.
  int files = 0;
  for (auto& e : fs::directory_iterator(dir)) files += e.is_regular_file();
  EXPECT_EQ(files, 1);
  // A save into a directory that cannot be written fails and leaves the old file intact.
  fs::permissions(dir, fs::perms::owner_read | fs::perms::owner_exec);
  if (::geteuid() != 0) {  // root ignores permissions
    EXPECT_THROW(save_snapshot(path, sample_snapshot()), Error);
    EXPECT_EQ(load_snapshot(path).params[0], 123.0f);
  }
  fs::permissions(dir, fs::perms::owner_all);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace pleno
