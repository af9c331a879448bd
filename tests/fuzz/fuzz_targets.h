#pragma once
// The fuzz targets: each takes one input as libFuzzer hands it over and returns 0. They are
// plain functions so the same code runs under libFuzzer (libfuzzer_entry.cpp, clang,
// -DPLENO_FUZZ=ON) and, without libFuzzer, over the committed corpus in every build
// (regression_main.cpp, ctest fuzz_regression_<name>).
#include <cstddef>
#include <cstdint>
#include <cstring>

namespace pleno::fuzz {

// The input is a transforms.json, loaded as an instant-ngp / nerfstudio file
// (load_transforms_dataset) and as Blender's transforms_train.json (load_blender_dataset), in a
// folder holding the fixture images (fuzz_util.h).
int transforms_one_input(const uint8_t* data, size_t size);
// The input is [u8 flags][u32 little-endian n][n bytes: cameras][rest: images]; flags bit 0 / 1
// write cameras / images as COLMAP text instead of binary. Loaded with load_colmap_dataset from
// DIR/sparse/0 with DIR/images holding a.png (4x4 RGB), b.jpg (4x4 RGB), c.png (6x3 grey).
int colmap_one_input(const uint8_t* data, size_t size);
// The input is a PNG or JPEG file (image) or an OpenEXR file (exr; inputs of the other kind are
// skipped): probe_image, read_image, then read_image_u8 and read_image_u16 (PNG/JPEG) or read_exr
// (EXR), with limits small enough that no header can make a decoder allocate gigabytes.
int image_one_input(const uint8_t* data, size_t size);
int exr_one_input(const uint8_t* data, size_t size);
// The input is a snapshot file: load_snapshot as is, then with its CRC fixed up (so mutations
// reach past the checksum), and every snapshot that loads is restored as the CLI and viewer do
// (Trainer(dataset, snapshot), model_from_snapshot) and rendered at 2x2 pixels.
int snapshot_one_input(const uint8_t* data, size_t size);

using TargetFn = int (*)(const uint8_t*, size_t);
struct Target {
  const char* name;  // also the corpus folder tests/fuzz/corpus/<name>/
  TargetFn run;
};
inline constexpr Target kTargets[] = {
    {"transforms", transforms_one_input},
    {"colmap", colmap_one_input},
    {"image", image_one_input},
    {"exr", exr_one_input},
    {"snapshot", snapshot_one_input},
};

// nullptr for an unknown name.
inline TargetFn find_target(const char* name) {
  for (const Target& t : kTargets)
    if (std::strcmp(t.name, name) == 0) return t.run;
  return nullptr;
}

}  // namespace pleno::fuzz
